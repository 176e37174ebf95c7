//! Model files: one `.safetensors` file holding the generator and discriminator weights (and,
//! for checkpoints, the Adam state) with JSON metadata (format, robot, config, history,
//! epoch). Written atomically; corrupt, truncated or foreign files are [`Error::File`].
//! Every tensor's bytes carry a CRC-32 in the metadata (key `crc32`), verified on load; files
//! written before the checksums (no `crc32` key) still load, unchecked.

use super::config::TrainConfig;
use super::generator::Generator;
use super::model::{History, IkModel};
use super::state::TrainState;
use crate::nn::{Activation, Adam, Float, Mlp, Tensor};
use crate::robot::{Robot, RobotSpec};
use crate::{Error, Result};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Written into every file; loading checks it.
pub const FORMAT_NAME: &str = "ganpso_rs-model";
/// Bumped whenever the layout changes incompatibly.
pub const FORMAT_VERSION: u32 = 1;

/// The fingerprint a checkpoint keeps of its training data: CRC-32 of `q` then `x`. The
/// rotations (`Dataset::rot`, dataset format 2) are not covered: they are a function of `q`
/// (checked against FK on load) that training recomputes rather than reads, and leaving them
/// out keeps the fingerprint of the same samples equal whether they come from a format-1 or
/// a format-2 file, or were generated (so checkpoints written before format 2 still resume).
pub(crate) fn dataset_crc(data: &crate::dataset::Dataset) -> u32 {
    let bytes: Vec<u8> = data.q.iter().chain(&data.x).flat_map(|v| v.to_le_bytes()).collect();
    crc32(&bytes)
}

/// CRC-32 (IEEE 802.3, reflected, as zlib and zip) of `bytes`, table-driven.
fn crc32(bytes: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
            *e = c;
        }
        t
    });
    !bytes.iter().fold(!0u32, |c, &b| table[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8))
}

/// Metadata key of the per-tensor checksums: a JSON object tensor name → CRC-32 of its bytes.
/// Files written before it existed have no such key and load unchecked.
const CHECKSUM_KEY: &str = "crc32";

/// Verifies every tensor of `st` against the checksums of the metadata (when present).
fn verify_checksums(st: &SafeTensors<'_>, meta: &HashMap<String, String>, path: &Path) -> Result<()> {
    let Some(js) = meta.get(CHECKSUM_KEY) else { return Ok(()) };
    let sums: HashMap<String, u32> =
        serde_json::from_str(js).map_err(|e| Error::file(path, format!("corrupt checksum metadata: {e}")))?;
    for (name, view) in st.tensors() {
        match sums.get(&name) {
            None => return Err(Error::file(path, format!("tensor {name:?} has no checksum"))),
            Some(&want) if crc32(view.data()) != want => {
                return Err(Error::file(
                    path,
                    format!("tensor {name:?} fails its CRC-32 checksum (corrupt file)"),
                ))
            }
            Some(_) => {}
        }
    }
    Ok(())
}

fn f32_bytes(v: &[Float]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn tensors_of(prefix: &str, tensors: Vec<Tensor<Float>>, out: &mut Vec<(String, Vec<usize>, Vec<u8>)>) {
    for (name, shape, data) in tensors {
        out.push((format!("{prefix}.{name}"), shape, f32_bytes(&data)));
    }
}

/// Saves `model` (and optionally the training state, for `--resume`) to `path`.
pub fn save(model: &IkModel, state: Option<&TrainState>, path: &Path) -> Result<()> {
    let bytes = to_bytes_named(model, state, path)?;
    crate::io::atomic_write(path, |f| {
        use std::io::Write;
        f.write_all(&bytes).map_err(|source| Error::Io { path: path.to_path_buf(), source })
    })
}

/// The bytes of a model file of `model` (what [`save`] writes; pickling uses it).
pub fn to_bytes(model: &IkModel) -> Result<Vec<u8>> {
    to_bytes_named(model, None, Path::new("<memory>"))
}

/// A model from the bytes of a model file (validated as [`load`] validates a file).
pub fn from_bytes(bytes: &[u8]) -> Result<IkModel> {
    Ok(parse(bytes, Path::new("<memory>"))?.0)
}

fn to_bytes_named(model: &IkModel, state: Option<&TrainState>, path: &Path) -> Result<Vec<u8>> {
    let mut t: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    tensors_of("generator", model.generator.tensors(), &mut t);
    tensors_of("discriminator", model.discriminator.tensors(), &mut t);
    if let Some(net) = &model.corrector {
        tensors_of("corrector", net.tensors(), &mut t);
    }
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), FORMAT_NAME.to_string());
    meta.insert("version".to_string(), FORMAT_VERSION.to_string());
    let js = |v: serde_json::Result<String>| {
        v.map_err(|e| Error::file(path, format!("cannot encode metadata: {e}")))
    };
    meta.insert("robot".to_string(), js(serde_json::to_string(&model.robot.spec()))?);
    meta.insert("config".to_string(), js(serde_json::to_string(&model.config))?);
    meta.insert("history".to_string(), js(serde_json::to_string(&model.history))?);
    if let Some(s) = state {
        meta.insert("epoch".to_string(), s.epoch.to_string());
        if let Some(c) = s.data {
            meta.insert("dataset_crc32".to_string(), c.to_string());
        }
        for (tag, opt) in [("opt_g", &s.opt_g), ("opt_d", &s.opt_d)] {
            let (steps, m, v) = opt.state();
            meta.insert(format!("{tag}.steps"), steps.to_string());
            t.push((format!("{tag}.m"), vec![m.len()], f32_bytes(m)));
            t.push((format!("{tag}.v"), vec![v.len()], f32_bytes(v)));
        }
        if !s.ema.is_empty() {
            t.push(("ema".to_string(), vec![s.ema.len()], f32_bytes(&s.ema)));
        }
    }
    let sums: BTreeMap<&str, u32> = t.iter().map(|(n, _, d)| (n.as_str(), crc32(d))).collect();
    meta.insert(CHECKSUM_KEY.to_string(), js(serde_json::to_string(&sums))?);
    let views: Vec<(String, TensorView<'_>)> = t
        .iter()
        .map(|(n, s, d)| TensorView::new(Dtype::F32, s.clone(), d).map(|v| (n.clone(), v)))
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| Error::file(path, format!("cannot build tensor: {e}")))?;
    let bytes = safetensors::serialize(views, Some(meta))
        .map_err(|e| Error::file(path, format!("cannot serialise: {e}")))?;
    sorted_header(bytes).map_err(|e| Error::file(path, format!("cannot serialise: {e}")))
}

/// The file with its header's JSON keys in sorted order (the metadata comes out of a
/// `HashMap`, in an order that changes from run to run), so that the same model is the same
/// bytes. The keys, values and so the header's length are unchanged.
fn sorted_header(mut bytes: Vec<u8>) -> std::result::Result<Vec<u8>, String> {
    let n = bytes.get(..8).and_then(|b| b.try_into().ok()).map(|b| u64::from_le_bytes(b) as usize);
    let n = n.filter(|&n| 8 + n <= bytes.len()).ok_or("header length out of range")?;
    let v: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).map_err(|e| e.to_string())?;
    let mut h = serde_json::to_vec(&v).map_err(|e| e.to_string())?;
    if h.len() > n {
        return Err(format!("sorted header is {} bytes, not {n}", h.len()));
    }
    h.resize(n, b' ');
    bytes[8..8 + n].copy_from_slice(&h);
    Ok(bytes)
}

fn read_tensors(st: &SafeTensors<'_>, prefix: &str, path: &Path) -> Result<Vec<Tensor<Float>>> {
    let mut out = Vec::new();
    for (name, view) in st.tensors() {
        if let Some(rest) = name.strip_prefix(&format!("{prefix}.")) {
            out.push((rest.to_string(), view.shape().to_vec(), f32_of(&view, &name, path)?));
        }
    }
    Ok(out)
}

fn f32_of(view: &TensorView<'_>, name: &str, path: &Path) -> Result<Vec<Float>> {
    if view.dtype() != Dtype::F32 {
        return Err(Error::file(path, format!("tensor {name:?} has dtype {:?}, expected F32", view.dtype())));
    }
    Ok(view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// The generator's networks of a model file, read into the shapes of `template` (what
/// `IkModel::new` builds for `config`).
fn read_generator(
    st: &SafeTensors<'_>,
    config: &TrainConfig,
    template: &Generator,
    path: &Path,
) -> Result<Generator> {
    let has_lead = template.lead().is_some();
    let read_net = |sizes: &[usize], prefix: &str| {
        let mut tensors = read_tensors(st, prefix, path)?;
        if has_lead && prefix == "generator" {
            // The shared main network's tensors; the lead network's are read on their own.
            tensors.retain(|(name, _, _)| !name.starts_with("lead."));
        }
        Mlp::from_tensors(sizes, template.net(0).hidden_activation(), Activation::Identity, &tensors)
            .map_err(|e| Error::file(path, format!("{prefix}: {e}")))
    };
    let gen_net = |prefix: &str| read_net(template.sizes(), prefix);
    // A generator split into experts (`expert_epochs`) keeps one network per code, under
    // `generator.expert{c}.`; one shared network is under `generator.` itself. A lead stage
    // (`lead_hidden`) adds `generator.lead.` or `generator.lead{c}.`.
    let experts = st.names().iter().any(|n| n.starts_with("generator.expert"));
    let lead_sizes = template.lead_nets().first().map(|n| n.sizes().to_vec());
    let lead_net = |prefix: &str| read_net(lead_sizes.as_deref().unwrap_or(&[]), prefix);
    let groups = if lead_sizes.is_some() { "experts and lead networks" } else { "experts" };
    let (main, lead) = if experts {
        if config.generator_nets() < 2 {
            return Err(Error::file(path, "expert networks in a file whose config has no expert phase"));
        }
        let nets = (0..config.codes)
            .map(|c| gen_net(&format!("generator.expert{c}")))
            .collect::<Result<Vec<_>>>()?;
        let lead = match lead_sizes {
            None => Vec::new(),
            Some(_) => (0..config.codes)
                .map(|c| lead_net(&format!("generator.lead{c}")))
                .collect::<Result<Vec<_>>>()?,
        };
        let known = |n: &str| {
            let of_code = |rest: Option<&str>| {
                rest.and_then(|r| r.split_once('.'))
                    .is_some_and(|(c, _)| c.parse::<usize>().is_ok_and(|c| c < config.codes))
            };
            of_code(n.strip_prefix("generator.expert"))
                || (!lead.is_empty() && of_code(n.strip_prefix("generator.lead")))
        };
        if let Some(n) = st.names().into_iter().find(|n| n.starts_with("generator.") && !known(n)) {
            return Err(Error::file(
                path,
                format!("tensor {n:?} is not a parameter of the {} {groups}", config.codes),
            ));
        }
        (nets, lead)
    } else {
        let lead = match lead_sizes {
            None => Vec::new(),
            Some(_) => vec![lead_net("generator.lead")?],
        };
        (vec![gen_net("generator")?], lead)
    };
    Ok(match template.lead() {
        Some(point) => Generator::with_lead(main, lead, point.clone()),
        None if main.len() == 1 => Generator::shared(main.into_iter().next().expect("one network")),
        None => Generator::from_experts(main),
    })
}

/// The correction pass of a model file: `corrector.` tensors in the shapes its config gives
/// (`correct_hidden`), or none when the file has none (a checkpoint, written before the
/// pass is fitted at the run's end). Tensors of a pass the config has not are an error.
fn read_corrector(
    st: &SafeTensors<'_>,
    robot: &Robot,
    config: &TrainConfig,
    path: &Path,
) -> Result<Option<Mlp<Float>>> {
    let tensors = read_tensors(st, "corrector", path)?;
    if tensors.is_empty() {
        return Ok(None);
    }
    if config.correct_hidden.is_empty() {
        return Err(Error::file(
            path,
            "correction-pass tensors in a file whose config has no correct_hidden",
        ));
    }
    Mlp::from_tensors(
        &super::correct::sizes(robot.dof(), config),
        Activation::Tanh,
        Activation::Identity,
        &tensors,
    )
    .map(Some)
    .map_err(|e| Error::file(path, format!("corrector: {e}")))
}

/// Loads a model file; also returns the training state when the file is a checkpoint.
pub fn load(path: &Path) -> Result<(IkModel, Option<TrainState>)> {
    parse(&crate::io::read(path)?, path)
}

fn parse(bytes: &[u8], path: &Path) -> Result<(IkModel, Option<TrainState>)> {
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| Error::file(path, format!("not a ganpso_rs model file (safetensors header: {e})")))?;
    let meta = header
        .metadata()
        .clone()
        .ok_or_else(|| Error::file(path, "no metadata: not a ganpso_rs model file"))?;
    let get = |k: &str| meta.get(k).ok_or_else(|| Error::file(path, format!("metadata lacks {k:?}")));
    if get("format")? != FORMAT_NAME {
        return Err(Error::file(path, format!("format {:?} is not {FORMAT_NAME:?}", get("format")?)));
    }
    let version: u32 = get("version")?.parse().map_err(|_| Error::file(path, "bad format version"))?;
    if version != FORMAT_VERSION {
        return Err(Error::file(
            path,
            format!("format version {version}, this build reads {FORMAT_VERSION}"),
        ));
    }
    let st =
        SafeTensors::deserialize(bytes).map_err(|e| Error::file(path, format!("corrupt tensors: {e}")))?;
    verify_checksums(&st, &meta, path)?;
    let bad_json =
        |what: &str, e: serde_json::Error| Error::file(path, format!("corrupt {what} metadata: {e}"));
    let spec: RobotSpec = serde_json::from_str(get("robot")?).map_err(|e| bad_json("robot", e))?;
    let config: TrainConfig = serde_json::from_str(get("config")?).map_err(|e| bad_json("config", e))?;
    let history: History = serde_json::from_str(get("history")?).map_err(|e| bad_json("history", e))?;
    let robot = Robot::from_spec(&spec).map_err(|e| Error::file(path, format!("robot metadata: {e}")))?;
    config.validate().map_err(|e| Error::file(path, format!("config metadata: {e}")))?;
    // The template is what `IkModel::new` builds for this config: its networks' sizes and
    // activations are the ones the tensors must be read into.
    let template = IkModel::new(&robot, &config)?;
    let wrap = |e: Error| Error::file(path, e.to_string());
    let generator = read_generator(&st, &config, &template.generator, path)?;
    let discriminator = Mlp::from_tensors(
        template.discriminator.sizes(),
        template.discriminator.hidden_activation(),
        Activation::Identity,
        &read_tensors(&st, "discriminator", path)?,
    )
    .map_err(wrap)?;
    let corrector = read_corrector(&st, &robot, &config, path)?;
    if corrector.is_none() && !meta.contains_key("epoch") && !history.correct_val_error_median.is_empty() {
        // A model file (not a checkpoint) whose history records a fitted pass: its tensors
        // were lost, and the model would silently predict without it. (Checkpoints are
        // exempt: they are written before a run's pass is fitted, and `train_from` drops a
        // pass with its history rows, so none carries the rows without the tensors.)
        return Err(Error::file(
            path,
            "the history records a correction pass, but the file has no corrector tensors",
        ));
    }
    let model =
        IkModel { robot, config, generator, discriminator, history, canon: template.canon, corrector };
    let state = match meta.get("epoch") {
        None => None,
        Some(e) => {
            let epoch: usize = e.parse().map_err(|_| Error::file(path, "bad epoch"))?;
            let opt = |tag: &str, lr: f64, beta1: f64| -> Result<Adam<Float>> {
                let steps: u64 =
                    get(&format!("{tag}.steps"))?.parse().map_err(|_| Error::file(path, "bad steps"))?;
                let m = st.tensor(&format!("{tag}.m")).map_err(|e| Error::file(path, e.to_string()))?;
                let v = st.tensor(&format!("{tag}.v")).map_err(|e| Error::file(path, e.to_string()))?;
                let mut a = Adam::with_params(lr, beta1, 0.999, 1e-8);
                a.set_state(steps, &f32_of(&m, tag, path)?, &f32_of(&v, tag, path)?).map_err(wrap)?;
                Ok(a)
            };
            let lr = model.config.lr;
            // A run stopped in its fine-tuning phase resumes with that phase's generator β1
            // (`schedule` sets it only on the phase's first epoch).
            let opt_g = opt("opt_g", lr, model.config.beta1_g(epoch.saturating_sub(1)))?;
            let opt_d = opt("opt_d", model.config.lr_d.unwrap_or(lr), model.config.beta1)?;
            let data = match meta.get("dataset_crc32") {
                None => None,
                Some(c) => Some(c.parse().map_err(|_| Error::file(path, "bad dataset_crc32"))?),
            };
            let ema = match st.tensor("ema") {
                Ok(a) => f32_of(&a, "ema", path)?,
                Err(_) => Vec::new(),
            };
            let total: usize = model.generator.all_nets().iter().map(Mlp::num_params).sum();
            if !ema.is_empty() && ema.len() != total {
                return Err(Error::file(
                    path,
                    format!("tensor \"ema\" has {} weights, the generator {total}", ema.len()),
                ));
            }
            Some(TrainState { epoch, opt_g, opt_d, data, ema })
        }
    };
    Ok((model, state))
}

#[cfg(test)]
pub(crate) fn crc32_for_tests(b: &[u8]) -> u32 {
    crc32(b)
}
