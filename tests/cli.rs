//! End-to-end tests of the `ganpso` binary (feature "cli").
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ganpso"))
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ganpso_cli_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    let out = bin().args(args).output().unwrap();
    if !out.status.success() {
        eprintln!("stderr: {}", String::from_utf8_lossy(&out.stderr));
    }
    out
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "command failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn write_config(d: &Path, body: &str) -> String {
    let p = d.join("cfg.toml");
    std::fs::write(&p, body).unwrap();
    p.to_string_lossy().into_owned()
}

const SMALL: &str = "robot = \"paper-arm\"\n[dataset]\nn = 1500\n[train]\nepochs = 4\nval_samples = 100\n";

#[test]
fn dataset_train_eval_solve_end_to_end() {
    let d = dir("e2e");
    let cfg = write_config(&d, SMALL);
    let data = d.join("data.npz");
    let model = d.join("m.safetensors");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let v = json(&run(&["--json", "dataset", "--config", &cfg, "--n", "1500", "--out", &s(&data)]));
    assert_eq!(v["n"], 1500);
    let v = json(&run(&[
        "--json",
        "--quiet",
        "train",
        "--config",
        &cfg,
        "--data",
        &s(&data),
        "--out",
        &s(&model),
    ]));
    assert_eq!(v["epochs"], 4);
    assert_eq!(v["interrupted"], false);
    assert!(model.exists());
    let v = json(&run(&["--json", "eval", "--model", &s(&model), "--n", "100"]));
    assert_eq!(v["targets"], 100);
    assert_eq!(v["unflagged_collisions"], 0);
    assert!(v["reachable_fraction"].as_f64().unwrap() > 0.9);
    let v = json(&run(&["--json", "solve", "--model", &s(&model), "--x", "0.08,0.02,0.06", "--x", "1,0,0"]));
    assert_eq!(v[0]["reachable"], true);
    assert_eq!(v[1]["reachable"], false);
    let q = v[0]["solutions"][0]["q"].as_array().unwrap();
    assert_eq!(q.len(), 3);
    // The text output works too.
    let out = run(&["eval", "--model", &s(&model), "--n", "50"]);
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("GRMSE"));
}

#[test]
fn resumed_training_equals_uninterrupted_and_matches_the_library() {
    let d = dir("resume");
    let cfg = write_config(&d, SMALL);
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let full = d.join("full.safetensors");
    let part = d.join("part.safetensors");
    assert!(run(&["--quiet", "train", "--config", &cfg, "--out", &s(&full), "--checkpoint-every", "1"])
        .status
        .success());
    assert!(run(&["--quiet", "train", "--config", &cfg, "--out", &s(&part), "--epochs", "2"])
        .status
        .success());
    let out = run(&["--quiet", "--json", "train", "--config", &cfg, "--out", &s(&part), "--resume"]);
    assert_eq!(json(&out)["epochs"], 4);
    let (a, _) = ganpso_rs::gan::load(&full).unwrap();
    let (b, _) = ganpso_rs::gan::load(&part).unwrap();
    assert_eq!(a.generator.params(), b.generator.params());
    assert_eq!(a.discriminator.params(), b.discriminator.params());
    // Same seed and config through the library API → the same model.
    let robot = ganpso_rs::preset("paper-arm").unwrap();
    let ds = ganpso_rs::dataset::Dataset::generate(&robot, 1500, 0, true).unwrap();
    let cfg = ganpso_rs::gan::TrainConfig { epochs: 4, val_samples: 100, ..Default::default() };
    let lib = ganpso_rs::gan::train(&robot, &ds, &cfg, &mut |_| true).unwrap();
    assert_eq!(lib.generator.params(), a.generator.params());
}

#[test]
fn sigkill_leaves_a_loadable_checkpoint_and_no_half_written_model() {
    let d = dir("kill");
    let cfg = write_config(
        &d,
        "robot = \"paper-arm\"\n[dataset]\nn = 1500\n[train]\nepochs = 100000\nval_samples = 50\n",
    );
    let out = d.join("m.safetensors");
    let ckpt = d.join("m.safetensors.ckpt");
    let mut child = bin()
        .args([
            "--quiet",
            "train",
            "--config",
            &cfg,
            "--out",
            &out.to_string_lossy(),
            "--checkpoint-every",
            "1",
        ])
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    // Wait for a few checkpoints, then kill mid-run.
    while t0.elapsed().as_secs() < 120 {
        if ckpt.exists() && t0.elapsed().as_millis() > 1500 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    assert!(ckpt.exists(), "no checkpoint written");
    let (m, state) = ganpso_rs::gan::load(&ckpt).expect("checkpoint loads after SIGKILL");
    let state = state.expect("checkpoint has training state");
    assert!(state.epoch >= 1 && m.history.val_error.len() == state.epoch);
    assert!(!out.exists(), "the final model must not exist for an unfinished run");
}

#[test]
fn bad_input_gives_clear_errors() {
    let d = dir("bad");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let cfg = write_config(&d, "robot = \"paper-arm\"\n[train]\nepoch = 3\n");
    let out = run(&["train", "--config", &cfg, "--out", &s(&d.join("m"))]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("epoch") && err.contains("cfg.toml"), "{err}");
    let cfg = write_config(&d, "robot = \"paper-arm\"\n[train]\nepochs = \"many\"\n");
    let err = String::from_utf8_lossy(&run(&["train", "--config", &cfg, "--out", &s(&d.join("m"))]).stderr)
        .into_owned();
    assert!(err.contains("epochs") && err.contains("cfg.toml"), "{err}");
    let err = String::from_utf8_lossy(&run(&["eval", "--model", &s(&d.join("missing.safetensors"))]).stderr)
        .into_owned();
    assert!(err.contains("missing.safetensors"), "{err}");
    // A dataset of another robot.
    let panda = d.join("panda.npz");
    assert!(run(&["dataset", "--robot", "panda", "--n", "50", "--out", &s(&panda)]).status.success());
    let cfg = write_config(&d, SMALL);
    let err = String::from_utf8_lossy(
        &run(&["train", "--config", &cfg, "--data", &s(&panda), "--out", &s(&d.join("m"))]).stderr,
    )
    .into_owned();
    assert!(err.contains("panda.npz") && err.contains("panda"), "{err}");
    let err = String::from_utf8_lossy(&run(&["solve", "--model", &s(&d.join("x")), "--x", "1,2"]).stderr)
        .into_owned();
    assert!(!err.is_empty());
    let err =
        String::from_utf8_lossy(&run(&["dataset", "--robot", "kuka", "--out", &s(&d.join("k.npz"))]).stderr)
            .into_owned();
    assert!(err.contains("paper-arm, puma560"), "{err}");
}

#[test]
fn shipped_configs_parse() {
    for f in
        ["paper", "default", "gan", "gan-pso-100", "quick", "panda-pose", "ur5-pose", "panda-pose-newton"]
    {
        let p = format!("{}/configs/{f}.toml", env!("CARGO_MANIFEST_DIR"));
        let d = dir(&format!("cfg_{f}"));
        // A 1-sample-epoch dry run would train; parsing is checked by `dataset`, which loads it.
        let out = run(&[
            "--json",
            "dataset",
            "--config",
            &p,
            "--n",
            "10",
            "--out",
            &d.join("x.npz").to_string_lossy(),
        ]);
        assert!(out.status.success(), "{f}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

/// The README's command-line block runs as written (in a scratch directory).
#[test]
fn readme_cli_example_runs() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let block =
        readme.split("```bash\n").find(|b| b.contains("ganpso dataset")).expect("README has a CLI block");
    let block = &block[..block.find("```").unwrap()];
    let d = dir("readme");
    let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/");
    let mut ran = 0;
    for line in block.lines() {
        let cmd = line.split('#').next().unwrap().trim();
        if !cmd.starts_with("ganpso ") {
            continue;
        }
        let args: Vec<String> =
            cmd.split_whitespace().skip(1).map(|a| a.replace("configs/", configs)).collect();
        let out = bin().current_dir(&d).args(&args).output().unwrap();
        assert!(out.status.success(), "{cmd}: {}", String::from_utf8_lossy(&out.stderr));
        ran += 1;
    }
    assert!(ran >= 5, "ran {ran} commands");
}

/// One checkpoint rule (`gan::train_resumable`): resume iff `--resume`; an existing checkpoint
/// without it is an error naming the file, and `--resume` without one is an error too.
#[test]
fn a_checkpoint_is_resumed_only_when_asked_and_never_deleted() {
    let d = dir("rule");
    let cfg = write_config(&d, SMALL);
    let out = d.join("m.safetensors");
    let s = out.to_string_lossy().into_owned();
    let resume = run(&["--quiet", "train", "--config", &cfg, "--out", &s, "--resume"]);
    assert_eq!(resume.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&resume.stderr).contains("no checkpoint"));
    assert!(run(&["--quiet", "train", "--config", &cfg, "--out", &s, "--epochs", "2"]).status.success());
    let ckpt = d.join("m.safetensors.ckpt");
    let before = std::fs::read(&ckpt).unwrap();
    let again = run(&["--quiet", "train", "--config", &cfg, "--out", &s]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert_eq!(again.status.code(), Some(2));
    assert!(err.contains("m.safetensors.ckpt") && err.contains("--resume"), "{err}");
    assert_eq!(std::fs::read(&ckpt).unwrap(), before, "the checkpoint is left as it was");
}

#[test]
fn every_command_is_listed_and_python_ones_say_what_to_install() {
    let help = run(&["--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    for c in ["dataset", "train", "eval", "solve", "trajectory", "tune", "reproduce", "sweep"] {
        assert!(text.contains(&format!("  {c} ")), "{c}: {text}");
    }
    for c in ["reproduce", "sweep"] {
        let out = run(&[c, "--out", "x"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2));
        assert!(err.contains("pip install .") && err.contains(&format!("ganpso {c}")), "{err}");
    }
}

#[test]
fn trajectory_and_tune_print_json() {
    let d = dir("traj");
    let cfg = write_config(&d, SMALL);
    let model = d.join("m.safetensors");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    assert!(run(&["--quiet", "train", "--config", &cfg, "--out", &s(&model)]).status.success());
    let v = json(&run(&[
        "--json",
        "trajectory",
        "--model",
        &s(&model),
        "--from",
        "0.08,-0.03,0.08",
        "--to",
        "0.08,0.03,0.08",
        "--steps",
        "10",
    ]));
    assert_eq!(v["q"].as_array().unwrap().len(), 10);
    assert_eq!(v["qdot"][0].as_array().unwrap().len(), 3);
    assert!(v["switches"].is_array());
    let wp = d.join("wp.txt");
    std::fs::write(&wp, "# x y z\n0.08 -0.02 0.08\n0.08, 0.0, 0.08\n0.08 0.02 0.08\n").unwrap();
    let v = json(&run(&["--json", "trajectory", "--model", &s(&model), "--waypoints", &s(&wp)]));
    assert_eq!(v["q"].as_array().unwrap().len(), 3);
    // A position path has no orientation errors (null); a pose path needs a pose model.
    assert!(v["orientation_error_rad"].as_array().unwrap().iter().all(|e| e.is_null()), "{v}");
    let out = run(&[
        "trajectory",
        "--model",
        &s(&model),
        "--from",
        "0.08,-0.03,0.08,0,0,0,1",
        "--to",
        "0.08,0.03,0.08,0,0,0,1",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(err.contains("pose path") && err.contains("trained on positions"), "{err}");
    let v = json(&run(&[
        "--json",
        "--quiet",
        "tune",
        "--config",
        &cfg,
        "--particles",
        "2",
        "--iterations",
        "1",
        "--epochs",
        "1",
    ]));
    assert!(v["best"]["lr"].as_f64().unwrap() > 0.0 && v["best"]["width"].as_u64().unwrap() >= 16);
}

/// The shipped Panda pose model.
const PANDA_POSE: &str =
    concat!(env!("CARGO_MANIFEST_DIR"), "/python/ganpso_rs/models/panda-pose.safetensors");

#[test]
fn trajectory_follows_pose_paths_of_a_pose_model() {
    use ganpso_rs::kinematics::{interpolate_pose, pose_error, pose_from_quaternion};
    let (m, _) = ganpso_rs::gan::load(Path::new(PANDA_POSE)).unwrap();
    // 0.2 m along y and down 5 cm while turning 45° about x (quaternion sin 22.5°, cos 22.5°).
    let (from, to) = ("0.4,0.1,0.5,1,0,0,0", "0.4,-0.1,0.45,0.9238795325112867,0.3826834323650898,0,0");
    let steps = 12;
    let v = json(&run(&[
        "--json",
        "trajectory",
        "--model",
        PANDA_POSE,
        "--from",
        from,
        "--to",
        to,
        "--steps",
        &steps.to_string(),
    ]));
    assert_eq!(v["unsolved"], 0, "{v}");
    let nums = |p: &str| p.split(',').map(|t| t.parse::<f64>().unwrap()).collect::<Vec<_>>();
    let (a, b) =
        (pose_from_quaternion("a", &nums(from)).unwrap(), pose_from_quaternion("b", &nums(to)).unwrap());
    let f64s =
        |v: &serde_json::Value| v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>();
    for t in 0..steps {
        // Position linear, orientation slerp; the JSON's errors are the errors of its q.
        let want = interpolate_pose(&a, &b, t as f64 / (steps - 1) as f64);
        assert_eq!(f64s(&v["x"][t]), want.pos.as_slice());
        let back =
            pose_from_quaternion("quat", &[want.pos.as_slice(), &f64s(&v["quat"][t])].concat()).unwrap();
        assert!(pose_error(&want, &back).1 < 1e-12, "waypoint {t}: the JSON quaternion is not the pose's");
        let q = f64s(&v["q"][t]);
        let (ep, er) = pose_error(&want, &m.robot.fk(&q));
        assert!(ep <= 1e-6 && er <= 1e-6, "waypoint {t}: {ep} m, {er} rad");
        assert!((v["error_m"][t].as_f64().unwrap() - ep).abs() < 1e-12);
        assert!((v["orientation_error_rad"][t].as_f64().unwrap() - er).abs() < 1e-12);
        assert_eq!(v["collision"][t], false);
    }
    // The orientation really turns: 45° between the ends.
    assert!((pose_error(&a, &b).1 - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    // A waypoints file of 7 numbers per line (commas or spaces), and the text output.
    let d = dir("pose_traj");
    let wp = d.join("poses.txt");
    std::fs::write(&wp, "# x y z qx qy qz qw\n0.4 0.1 0.5 1 0 0 0\n0.4, 0.0, 0.5, 1, 0, 0, 0\n0.4 -0.1 0.5 2 0 0 0 # normalised\n")
        .unwrap();
    let wps = wp.to_string_lossy().into_owned();
    let v = json(&run(&["--json", "trajectory", "--model", PANDA_POSE, "--waypoints", &wps]));
    assert_eq!((v["q"].as_array().unwrap().len(), v["unsolved"].as_u64()), (3, Some(0)));
    assert_eq!(f64s(&v["quat"][2]), [1.0, 0.0, 0.0, 0.0], "the non-unit quaternion is reported normalised");
    assert!(f64s(&v["orientation_error_rad"]).iter().all(|e| *e <= 1e-6));
    let out = run(&["trajectory", "--model", PANDA_POSE, "--waypoints", &wps]);
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("orientation error"));
    // Clear errors: mixed points, a position path for a pose model, bad quaternions.
    let fails = |args: &[&str], want: &[&str]| {
        let out = run(&[&["trajectory", "--model", PANDA_POSE][..], args].concat());
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        for w in want {
            assert!(err.contains(w), "{args:?}: {w:?} not in {err}");
        }
    };
    std::fs::write(&wp, "0.4 0.1 0.5 1 0 0 0\n\n0.4 0.0 0.5\n").unwrap();
    fails(&["--waypoints", &wps], &["poses.txt", "line 3", "3 numbers", "line 1 has 7"]);
    fails(&["--from", from, "--to", "0.4,-0.1,0.45"], &["--from has 7 numbers and --to 3"]);
    fails(&["--from", "0.4,0.1,0.5", "--to", "0.4,-0.1,0.45"], &["trained on full poses", "qx,qy,qz,qw"]);
    fails(&["--from", "0.4,0.1,0.5,0,0,0,0", "--to", to], &["--from", "zero norm"]);
    fails(&["--from", "0.4,0.1,0.5,1,0,0", "--to", to], &["--from", "x,y,z,qx,qy,qz,qw"]);
}

#[test]
fn eval_of_a_pose_model_on_a_dataset_file_uses_its_poses() {
    let d = dir("pose_eval");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let (data, paper) = (d.join("panda.npz"), d.join("paper.npz"));
    assert!(run(&["dataset", "--robot", "panda", "--n", "12", "--seed", "5", "--out", &s(&data)])
        .status
        .success());
    let v = json(&run(&["--json", "eval", "--model", PANDA_POSE, "--data", &s(&data), "--n-solutions", "2"]));
    assert_eq!(v["targets"], 12, "{v}");
    // Every pose of the file is solved exactly: the solver saw the file's orientations.
    assert_eq!(v["generator"]["success"], 1.0, "{v}");
    assert!(v["raw"]["median_deg"].as_f64().unwrap() > 0.0);
    // A dataset of another robot is a clear error.
    assert!(run(&["dataset", "--robot", "paper-arm", "--n", "12", "--out", &s(&paper)]).status.success());
    let out = run(&["eval", "--model", PANDA_POSE, "--data", &s(&paper)]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

const TWO_LINK_URDF: &str = r#"<robot name="two">
  <link name="base"><collision><geometry><cylinder radius="0.03" length="0.05"/></geometry></collision></link>
  <link name="upper"><collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.02" length="0.2"/></geometry></collision></link>
  <link name="fore"><collision><origin xyz="0.075 0 0"/><geometry><box size="0.15 0.02 0.02"/></geometry></collision></link>
  <link name="tip"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3"/></joint>
  <joint name="pitch" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2"/></joint>
  <joint name="flange" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="0.15 0 0"/></joint>
</robot>"#;

#[test]
fn urdf_robots_on_the_command_line() {
    let d = dir("urdf");
    let urdf = d.join("two.urdf");
    std::fs::write(&urdf, TWO_LINK_URDF).unwrap();
    let u = urdf.to_str().unwrap();
    let info = json(&run(&["robot", "info", u, "--json"]));
    assert_eq!(info["dof"], 2);
    assert_eq!(info["joints"][1]["name"], "pitch");
    assert_eq!(info["links"], serde_json::json!(["base", "upper", "fore"]));
    assert_eq!(info["bodies"].as_array().unwrap().len(), 3);
    let preset = json(&run(&["robot", "info", "panda", "--json"]));
    assert_eq!(preset["dof"], 7);
    // dataset → train → solve on the URDF robot; the dataset is tied to it by its hash.
    let data = d.join("data.npz");
    let model = d.join("m.safetensors");
    run(&["dataset", "--robot", u, "--n", "800", "--out", data.to_str().unwrap(), "--quiet"]);
    run(&[
        "train",
        "--robot",
        u,
        "--data",
        data.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--epochs",
        "2",
        "--quiet",
    ]);
    let r = ganpso_rs::robot::Robot::from_urdf(TWO_LINK_URDF, &Default::default()).unwrap();
    let p = r.position(&[0.3, 0.5]);
    let x = format!("{:?},{:?},{:?}", p[0], p[1], p[2]);
    let sol = json(&run(&["solve", "--model", model.to_str().unwrap(), "--x", &x, "--json"]));
    assert_eq!(sol[0]["reachable"], true, "{sol}");
    // The dataset of one robot is refused for another, naming both.
    let other = bin()
        .args([
            "train",
            "--robot",
            "paper-arm",
            "--data",
            data.to_str().unwrap(),
            "--out",
            d.join("x.safetensors").to_str().unwrap(),
            "--epochs",
            "1",
            "--quiet",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && err.contains("two") && err.contains("paper-arm"), "{err}");
}
