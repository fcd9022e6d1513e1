//! `trajectory.csv`: one row per step k < N, the state x_k and control u_k at t_k = k dt.

use super::ReportError;
use pe_hybrid::plan::Plan;
use std::io::Write;
use std::path::Path;

/// The header, exactly.
pub const HEADER: &str = "t,theta,theta_dot,tau_p,u1,tau_m,theta_ref,theta_dot_ref";

/// Renders the CSV text.
pub fn render(plan: &Plan) -> String {
    let mut out = String::with_capacity(plan.solution.controls.len() * 120);
    out.push_str(HEADER);
    out.push('\n');
    for (k, (x, u)) in plan
        .solution
        .states
        .iter()
        .zip(&plan.solution.controls)
        .enumerate()
    {
        let (r, rv) = plan.reference[k];
        let t = k as f64 * plan.dt;
        out.push_str(&format!(
            "{t},{},{},{},{},{},{r},{rv}\n",
            x[0], x[1], x[2], u[0], u[1]
        ));
    }
    out
}

/// Writes the CSV file.
pub fn write(path: &Path, plan: &Plan) -> Result<(), ReportError> {
    let io = |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(render(plan).as_bytes()).map_err(io)
}
