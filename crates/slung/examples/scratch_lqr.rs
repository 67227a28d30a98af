use faer::Mat;
use slung::control::riccati::max_real_eigenvalue;
use slung::control::solve_care;
use slung::linearize::linearize;
use slung::{Scenario, symmetric_formation};
fn main() {
    for n in [2usize, 3, 4, 6, 10, 16] {
        let team = Scenario::parse(&format!("[team]\ncount = {n}\n")).unwrap().team().unwrap();
        let eq = symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
        let t0 = std::time::Instant::now();
        let lin = linearize(&team, &eq.state, &eq.input);
        let tl = t0.elapsed();
        let ne = lin.a.nrows();
        let lay = team.layout();
        let mut q = Mat::<f64>::identity(ne, ne);
        for i in 0..n { for k in 0..3 { let j = lay.quad_error(i).start + k; q[(j, j)] = 10.0; } }
        for k in 0..3 { let j = lay.load_error().start + k; q[(j, j)] = 10.0; }
        let r = Mat::<f64>::identity(4 * n, 4 * n);
        let t1 = std::time::Instant::now();
        let sol = solve_care(lin.a.as_ref(), lin.b.as_ref(), q.as_ref(), r.as_ref());
        let tc = t1.elapsed();
        match sol {
            Ok(s) => {
                let acl = &lin.a - &lin.b * &s.k;
                let minre = acl.eigenvalues().unwrap().iter().map(|e| e.re).fold(f64::INFINITY, f64::min);
                println!("n={n}: lin {:?} care {:?} res {:e} sign {} newton {} max re {:.4} min re {:.2} {}", tl, tc, s.residual, s.sign_iterations, s.newton_steps, s.max_closed_loop_real, minre, max_real_eigenvalue(acl.as_ref()));
            }
            Err(e) => println!("n={n}: {e}"),
        }
    }
}
