use ganpso_rs::dataset::Dataset;
use ganpso_rs::kinematics::{paper_arm_ik, preset};
use nalgebra::Vector3;
fn main() {
    let robot = preset("paper-arm").unwrap();
    let test = Dataset::generate(&robot, 200, 77, true).unwrap();
    let i = 86;
    let x = &test.x[3 * i..3 * i + 3];
    let q = &test.q[3 * i..3 * i + 3];
    println!("x {x:?} q {q:?} clearance {}", robot.clearance(q));
    let mut br = [0.0; 12];
    paper_arm_ik(&robot, &Vector3::new(x[0], x[1], x[2]), &mut br);
    for b in br.chunks(3) {
        if !b[0].is_nan() {
            println!("branch {b:?} clearance {:.5} pair {:?}", robot.clearance(b), robot.contact(b).pair);
        }
    }
    let cfg = ganpso_rs::pso::RefineConfig::default();
    let bounds = ganpso_rs::pso::joint_box(&robot);
    let t = Vector3::new(x[0], x[1], x[2]);
    for (k, q0) in [[q[0] + 0.3, q[1] - 0.2, q[2] - 0.3], [0.0, 0.5, 1.0], [1.0, -1.0, 2.0], [-0.5, 0.0, 2.0]].iter().enumerate() {
        let r = ganpso_rs::pso::refine_one(&robot, &bounds, &t, q0, &cfg, k as u64);
        println!("from {q0:?}: q {:?} err {:.3e} cl {:.5} evals {}", r.q, r.error, r.clearance, r.evaluations);
        let mut qq = q0.to_vec();
        let e = ganpso_rs::kinematics::dls_position(&robot, &t, &mut qq, 30, 1e-13);
        println!("   dls only: {qq:?} err {e:.3e} cl {:.5}", robot.clearance(&qq));
    }
}
#[allow(dead_code)]
fn more() {}
