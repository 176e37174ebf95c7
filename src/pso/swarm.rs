//! The swarm loop: one sequential core shared by the single- and many-swarm entry points.

use rand::Rng as _; // next_u64
use rayon::prelude::*;

use serde::{Deserialize, Serialize};

use super::{BatchObjective, Bounds, PsoConfig, PsoResult};
use crate::error::{ensure_finite, Error, Result};
use crate::rng::{stream, uniform, Rng};

/// One swarm of a [`minimize_many`] batch: its objective, box and optional k×d seed positions.
/// The box and seeds are borrowed, so thousands of swarms can share one joint-limit box.
#[derive(Clone, Debug)]
pub struct Problem<'a, O> {
    pub objective: O,
    pub bounds: &'a Bounds,
    pub init: Option<&'a [f64]>,
}

impl<'a, O> Problem<'a, O> {
    /// A problem without seed positions.
    pub fn new(objective: O, bounds: &'a Bounds) -> Self {
        Problem { objective, bounds, init: None }
    }

    /// Sets k×d seed positions (row-major) for the first k particles.
    pub fn with_init(mut self, init: &'a [f64]) -> Self {
        self.init = Some(init);
        self
    }
}

/// Minimises `obj` over `bounds` with one swarm (random streams of swarm index 0).
///
/// `init`: optional k×d seed positions (row-major, k ≤ particles) for the first k particles,
/// clamped into the box; the rest start uniform in the box. Parallelism comes from the
/// objective's [`BatchObjective::evaluate`] (e.g. [`PerParticle`](super::PerParticle)); the
/// update step itself is sequential, which is cheaper than rayon dispatch at swarm sizes.
pub fn minimize(
    obj: &dyn BatchObjective,
    bounds: &Bounds,
    cfg: &PsoConfig,
    init: Option<&[f64]>,
) -> Result<PsoResult> {
    run(obj, bounds, cfg, init, 0, Eval::Parallel, &mut Workspace::default())
}

/// Like [`minimize`] but never touches rayon: scores with [`BatchObjective::evaluate_seq`] and
/// draws from the streams of `swarm_index`. `minimize_seq(.., 0)` equals `minimize(..)` for
/// objectives whose two entry points agree.
pub fn minimize_seq(
    obj: &dyn BatchObjective,
    bounds: &Bounds,
    cfg: &PsoConfig,
    init: Option<&[f64]>,
    swarm_index: u64,
) -> Result<PsoResult> {
    run(obj, bounds, cfg, init, swarm_index, Eval::Sequential, &mut Workspace::default())
}

/// Runs one independent swarm per problem, in parallel over swarms (each swarm sequential,
/// as [`minimize_seq`] with `swarm_index = i`). Results are in problem order; on failure the
/// error of the lowest-index failing swarm is returned.
pub fn minimize_many<O: BatchObjective>(
    problems: &[Problem<'_, O>],
    cfg: &PsoConfig,
) -> Result<Vec<PsoResult>> {
    cfg.validate()?;
    let results: Vec<Result<PsoResult>> = problems
        .par_iter()
        .enumerate()
        .map_init(Workspace::default, |ws, (i, p)| {
            run(&p.objective, p.bounds, cfg, p.init, i as u64, Eval::Sequential, ws)
        })
        .collect();
    results.into_iter().collect()
}

/// Like [`minimize_many`], but swarm `i`'s problem is built on demand by `make(i)` on the
/// worker that runs it, so no problem list is materialised. An `Err` from `make` counts as
/// that swarm's failure.
pub fn minimize_many_with<'a, O, F>(n_swarms: usize, cfg: &PsoConfig, make: F) -> Result<Vec<PsoResult>>
where
    O: BatchObjective,
    F: Fn(usize) -> Result<Problem<'a, O>> + Sync,
{
    cfg.validate()?;
    let results: Vec<Result<PsoResult>> = (0..n_swarms)
        .into_par_iter()
        .map_init(Workspace::default, |ws, i| {
            let p = make(i)?;
            run(&p.objective, p.bounds, cfg, p.init, i as u64, Eval::Sequential, ws)
        })
        .collect();
    results.into_iter().collect()
}

/// Which objective entry point a run calls.
#[derive(Clone, Copy)]
enum Eval {
    Parallel,
    Sequential,
}

/// Swarm buffers, reused across the swarms a worker runs (P = particles, d = dims).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Workspace {
    x: Vec<f64>,       // P×d positions
    v: Vec<f64>,       // P×d velocities
    pbest_x: Vec<f64>, // P×d personal bests
    #[serde(with = "inf_as_null")]
    pbest_cost: Vec<f64>, // P
    #[serde(with = "inf_as_null")]
    cost: Vec<f64>, // P, current costs
    g: Vec<f64>,       // d, global best of the previous iteration
    vmax: Vec<f64>,    // d, velocity limit
    rngs: Vec<Rng>,    // P, one stream per particle
}

/// JSON has no infinity: +inf costs (and NaN, which the swarm treats as +inf) are written as
/// null and read back as +inf.
mod inf_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter().map(|x| x.is_finite().then_some(*x)).collect::<Vec<Option<f64>>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?.into_iter().map(|x| x.unwrap_or(f64::INFINITY)).collect())
    }
}

/// Largest swarm (particles × dimensions) a run accepts: far beyond any useful size, but an
/// error instead of an allocation failure for absurd settings.
const MAX_SWARM_VALUES: usize = 1 << 28;

/// Where a swarm run stands: its buffers plus the iteration bookkeeping. The positions in
/// `ws.x` are always the ones awaiting costs (until the run is finished).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct State {
    ws: Workspace,
    /// Index of the global best particle.
    gi: usize,
    /// Updates done.
    done: usize,
    #[serde(with = "inf_as_null")]
    history: Vec<f64>,
    converged: bool,
    /// Whether the initial positions have been scored.
    started: bool,
}

impl State {
    /// Positions (seeds, clamped, or uniform) and velocities of a new swarm; they await costs.
    fn start(
        mut ws: Workspace,
        bounds: &Bounds,
        cfg: &PsoConfig,
        init: Option<&[f64]>,
        swarm: u64,
    ) -> Result<State> {
        cfg.validate()?;
        let (d, p) = (bounds.dim(), cfg.particles);
        if p.checked_mul(d).is_none_or(|n| n > MAX_SWARM_VALUES) {
            return Err(Error::invalid(
                "PsoConfig.particles",
                format!(
                    "{p} particles × {d} dimensions is too large a swarm (at most {MAX_SWARM_VALUES} values)"
                ),
            ));
        }
        crate::limits::check_bytes("swarm", crate::limits::bytes_of(&[p, 3 * d + 2], 8))?;
        let k = seed_rows(init, d, p)?;
        let (lo, hi) = (bounds.lower(), bounds.upper());
        let Workspace { x, v, pbest_x, pbest_cost, cost, g, vmax, rngs } = &mut ws;

        vmax.clear();
        vmax.extend(lo.iter().zip(hi).map(|(l, h)| cfg.velocity_clamp * (h - l)));
        rngs.clear();
        rngs.extend((0..p as u64).map(|i| stream(cfg.seed, swarm, i)));
        for buf in [&mut *x, &mut *v, &mut *pbest_x] {
            buf.clear();
            buf.resize(p * d, 0.0);
        }
        cost.clear();
        cost.resize(p, 0.0);
        pbest_cost.clear();
        g.clear();
        g.resize(d, 0.0);

        // Start: seeds (clamped) or uniform positions; velocities uniform in ±vmax.
        let rows = x.chunks_exact_mut(d).zip(v.chunks_exact_mut(d)).zip(rngs.iter_mut());
        for (i, ((xi, vi), rng)) in rows.enumerate() {
            if i < k {
                xi.copy_from_slice(&init.unwrap_or_default()[i * d..(i + 1) * d]);
                bounds.clamp(xi);
            } else {
                for ((xj, l), h) in xi.iter_mut().zip(lo).zip(hi) {
                    *xj = uniform(rng, *l, *h).min(*h); // min: guard against rounding past hi
                }
            }
            for (vj, vm) in vi.iter_mut().zip(vmax.iter()) {
                *vj = uniform(rng, -vm, *vm);
            }
        }
        let history = Vec::with_capacity(cfg.iterations.saturating_add(1).min(1 << 16));
        Ok(State { ws, gi: 0, done: 0, history, converged: false, started: false })
    }

    fn finished(&self, cfg: &PsoConfig) -> bool {
        self.started && (self.converged || self.done >= cfg.iterations)
    }

    /// Takes the costs in `ws.cost` (NaN → +inf) of the positions in `ws.x`: updates the
    /// personal and global bests and the stopping tests, then, unless the run is finished,
    /// moves the swarm to the next positions to score.
    fn absorb(&mut self, bounds: &Bounds, cfg: &PsoConfig) {
        let d = bounds.dim();
        let Workspace { x, v, pbest_x, pbest_cost, cost, g, vmax, rngs } = &mut self.ws;
        for c in cost.iter_mut() {
            if c.is_nan() {
                *c = f64::INFINITY;
            }
        }
        let hit_target = |best: f64| cfg.target_cost.is_some_and(|t| best <= t);
        if !self.started {
            pbest_x.copy_from_slice(x);
            pbest_cost.extend_from_slice(cost);
            self.gi = argmin(pbest_cost);
            self.history.push(pbest_cost[self.gi]);
            self.converged = hit_target(pbest_cost[self.gi]);
            self.started = true;
        } else {
            for (i, (&c, pc)) in cost.iter().zip(pbest_cost.iter_mut()).enumerate() {
                if c < *pc {
                    *pc = c;
                    pbest_x[i * d..(i + 1) * d].copy_from_slice(&x[i * d..(i + 1) * d]);
                }
            }
            self.gi = argmin(pbest_cost);
            self.done += 1;
            let (done, best) = (self.done, pbest_cost[self.gi]);
            self.history.push(best);
            // NaN (inf − inf) compares false, so an all-infinite swarm never "converges".
            let stalled =
                cfg.tol > 0.0 && done >= cfg.patience && self.history[done - cfg.patience] - best < cfg.tol;
            self.converged = hit_target(best) || stalled;
        }
        if !self.converged && self.done < cfg.iterations {
            let gi = self.gi;
            g.copy_from_slice(&pbest_x[gi * d..(gi + 1) * d]);
            let (lo, hi) = (bounds.lower(), bounds.upper());
            let motion =
                Motion { lo, hi, vmax, w: cfg.inertia, cp: cfg.c_p * TO_UNIT, cg: cfg.c_g * TO_UNIT };
            motion.step_swarm(x, v, pbest_x, g, rngs, d);
        }
    }

    fn result(&self, d: usize, particles: usize) -> PsoResult {
        let gi = self.gi;
        PsoResult {
            best_x: self.ws.pbest_x[gi * d..(gi + 1) * d].to_vec(),
            best_cost: self.ws.pbest_cost[gi],
            iterations: self.done,
            evaluations: (self.done + 1) * particles,
            history: self.history.clone(),
            converged: self.converged,
        }
    }
}

/// Constants of the update rule.
struct Motion<'a> {
    lo: &'a [f64],
    hi: &'a [f64],
    vmax: &'a [f64],
    w: f64,
    cp: f64, // c_p·2^-32 and c_g·2^-32: the scale of the 32-bit draws is folded in (exact)
    cg: f64,
}

impl Motion<'_> {
    /// One swarm update (eqs. 35–36) with absorbing walls. `x`, `v`, `pbest`: P×d; `g`: d.
    /// Particle `i` draws one 64-bit number per dimension, in dimension order, from `rngs[i]`.
    fn step_swarm(&self, x: &mut [f64], v: &mut [f64], pbest: &[f64], g: &[f64], rngs: &mut [Rng], d: usize) {
        let rows =
            x.chunks_exact_mut(d).zip(v.chunks_exact_mut(d)).zip(pbest.chunks_exact(d)).zip(rngs.iter_mut());
        for (((xi, vi), pi), rng) in rows {
            let mut r = rng.clone(); // local copy: keeps the state in registers
            let dims = xi
                .iter_mut()
                .zip(vi.iter_mut())
                .zip(pi.iter().zip(g))
                .zip(self.lo.iter().zip(self.hi))
                .zip(self.vmax);
            for ((((xj, vj), (pj, gj)), (lo, hi)), vm) in dims {
                let (rp, rg) = draw_pair(&mut r);
                let vel = self.w * *vj + self.cp * rp * (pj - *xj) + self.cg * rg * (gj - *xj);
                let vel = clamp(vel, -vm, *vm);
                let pos = *xj + vel;
                let wall = clamp(pos, *lo, *hi);
                *xj = wall;
                *vj = if wall == pos { vel } else { 0.0 };
            }
            *rng = r;
        }
    }
}

/// 2^-32: turns a 32-bit draw into a uniform in [0, 1).
const TO_UNIT: f64 = 1.0 / 4_294_967_296.0;

/// `r_p, r_g` (times 2^32) from one 64-bit draw: 32 bits each is ample for the PSO
/// coefficients and halves the generator work of two `uniform` calls.
#[inline(always)]
fn draw_pair(rng: &mut Rng) -> (f64, f64) {
    let u = rng.next_u64();
    ((u >> 32) as f64, (u as u32) as f64)
}

/// `v` clamped to `[lo, hi]` (lo ≤ hi guaranteed by the caller, so no check as in f64::clamp).
#[inline(always)]
fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

/// Number k of seed rows in `init` (k×d, k ≤ p, finite).
fn seed_rows(init: Option<&[f64]>, d: usize, p: usize) -> Result<usize> {
    let Some(s) = init else { return Ok(0) };
    if s.len() % d != 0 || s.len() / d > p {
        return Err(Error::shape(
            "PSO init",
            format!("k×{d} values with k <= {p} particles"),
            format!("{} values", s.len()),
        ));
    }
    ensure_finite("PSO init", s)?;
    Ok(s.len() / d)
}

/// Index of the lowest cost; ties go to the lowest index.
#[inline]
fn argmin(c: &[f64]) -> usize {
    let mut best = 0;
    for (i, &v) in c.iter().enumerate().skip(1) {
        if v < c[best] {
            best = i;
        }
    }
    best
}

/// Scores `x` (P×d) into `out` (P); unwritten entries stay NaN (counted as +inf).
fn score(obj: &dyn BatchObjective, mode: Eval, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
    out.fill(f64::NAN);
    match mode {
        Eval::Parallel => obj.evaluate(x, d, out),
        Eval::Sequential => obj.evaluate_seq(x, d, out),
    }
}

/// The swarm loop shared by every entry point (the same steps as driving a [`Swarm`]).
fn run(
    obj: &dyn BatchObjective,
    bounds: &Bounds,
    cfg: &PsoConfig,
    init: Option<&[f64]>,
    swarm: u64,
    mode: Eval,
    ws: &mut Workspace,
) -> Result<PsoResult> {
    let d = bounds.dim();
    cfg.validate_run()?;
    let mut st = State::start(std::mem::take(ws), bounds, cfg, init, swarm)?;
    loop {
        crate::cancel::check("swarm")?;
        score(obj, mode, &st.ws.x, d, &mut st.ws.cost)?;
        st.absorb(bounds, cfg);
        if st.finished(cfg) {
            break;
        }
    }
    let res = st.result(d, cfg.particles);
    *ws = st.ws;
    Ok(res)
}

/// A swarm driven from outside, one batch of positions at a time ("ask/tell"): for
/// objectives that cannot be called from inside the loop, such as trainings scheduled by Ray
/// Tune. Asking and telling the costs of every batch gives exactly the run of
/// [`minimize_seq`] with the same `swarm_index` (the same steps, streams and stopping tests).
/// The whole state serialises (serde, e.g. JSON via [`Swarm::to_json`]) so a run can stop and
/// resume elsewhere.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Swarm {
    bounds: Bounds,
    cfg: PsoConfig,
    state: State,
}

impl Swarm {
    /// A new swarm; its initial positions are the first batch to score.
    pub fn new(bounds: Bounds, cfg: PsoConfig, init: Option<&[f64]>, swarm_index: u64) -> Result<Swarm> {
        let state = State::start(Workspace::default(), &bounds, &cfg, init, swarm_index)?;
        Ok(Swarm { bounds, cfg, state })
    }

    pub fn dim(&self) -> usize {
        self.bounds.dim()
    }

    pub fn particles(&self) -> usize {
        self.cfg.particles
    }

    pub fn config(&self) -> &PsoConfig {
        &self.cfg
    }

    pub fn bounds(&self) -> &Bounds {
        &self.bounds
    }

    /// Index of the batch [`Swarm::ask`] returns: 0 = the initial positions, t = after t
    /// updates.
    pub fn iteration(&self) -> usize {
        self.state.done + usize::from(self.state.started)
    }

    /// Whether the run is over (iteration limit or a stopping test).
    pub fn is_finished(&self) -> bool {
        self.state.finished(&self.cfg)
    }

    /// The positions (P×d, row-major) awaiting costs, or `None` once finished.
    pub fn ask(&self) -> Option<&[f64]> {
        (!self.is_finished()).then_some(&self.state.ws.x[..])
    }

    /// The costs (P values, NaN counts as +inf) of the positions last asked for; moves the
    /// swarm on. Errors if the run is finished or `costs` has the wrong length.
    pub fn tell(&mut self, costs: &[f64]) -> Result<()> {
        if self.is_finished() {
            return Err(Error::invalid("Swarm.tell", "the run is finished; nothing awaits costs"));
        }
        if costs.len() != self.cfg.particles {
            return Err(Error::shape(
                "Swarm.tell costs",
                format!("{} values (one per particle)", self.cfg.particles),
                format!("{} values", costs.len()),
            ));
        }
        self.state.ws.cost.copy_from_slice(costs);
        self.state.absorb(&self.bounds, &self.cfg);
        Ok(())
    }

    /// The best found so far (`None` before the first [`Swarm::tell`]).
    pub fn result(&self) -> Option<PsoResult> {
        self.state.started.then(|| self.state.result(self.dim(), self.cfg.particles))
    }

    /// The full state as JSON (costs of +inf are written as null).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("swarm state serialises")
    }

    /// A swarm from [`Swarm::to_json`]; checks that the parts fit together.
    pub fn from_json(s: &str) -> Result<Swarm> {
        let sw: Swarm = serde_json::from_str(s)
            .map_err(|e| Error::Config { key: "swarm state".into(), reason: e.to_string() })?;
        sw.cfg.validate()?;
        let (p, d, st) = (sw.cfg.particles, sw.dim(), &sw.state);
        let w = &st.ws;
        if p.checked_mul(d).is_none_or(|n| n > MAX_SWARM_VALUES) {
            return Err(Error::Config {
                key: "swarm state".into(),
                reason: format!("{p} × {d} swarm too large"),
            });
        }
        let fits = w.x.len() == p * d
            && w.v.len() == p * d
            && w.pbest_x.len() == p * d
            && w.cost.len() == p
            && w.pbest_cost.len() == if st.started { p } else { 0 }
            && w.g.len() == d
            && w.vmax.len() == d
            && w.rngs.len() == p
            && st.gi < p
            && st.history.len() == st.done + usize::from(st.started)
            && st.done <= sw.cfg.iterations
            && (st.started || st.done == 0);
        if !fits {
            return Err(Error::Config {
                key: "swarm state".into(),
                reason: format!("buffers do not match {p} particles × {d} dimensions"),
            });
        }
        let bad = |what: &str| Error::Config { key: "swarm state".into(), reason: what.to_string() };
        for (name, v) in
            [("positions", &w.x), ("velocities", &w.v), ("best positions", &w.pbest_x), ("g", &w.g)]
        {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(bad(&format!("non-finite {name}")));
            }
        }
        let (lo, hi) = (sw.bounds.lower(), sw.bounds.upper());
        let vmax_ok =
            w.vmax.iter().zip(lo.iter().zip(hi)).all(|(v, (l, h))| *v == sw.cfg.velocity_clamp * (h - l));
        let inside = |x: &[f64]| x.chunks_exact(d).all(|r| sw.bounds.contains(r));
        // (Personal bests are only set by the first tell.)
        if !vmax_ok || !inside(&w.x) || (st.started && !inside(&w.pbest_x)) {
            return Err(bad(
                "positions outside the bounds or a velocity limit that does not match the config",
            ));
        }
        if w.pbest_cost.iter().chain(&w.cost).chain(&st.history).any(|c| c.is_nan()) {
            return Err(bad("NaN cost"));
        }
        Ok(sw)
    }
}
