//! Solve a g2o 3-D pose graph: `g2o_solve IN.g2o OUT.g2o [--init odometry|chordal] [--solver lm|gn] [--rel-tol X] [--json] [--parallel-factorization]`.
//! Used by bench/posegraph/run.sh.

use seachange_graph::{Init, Method, SolverOptions, solve_g2o_with};
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut pos = Vec::new();
    let mut init = Init::Odometry;
    let mut method = Method::Lm;
    let mut json = false;
    let mut parallel_factorization = false;
    let mut rel_tol = SolverOptions::default().relative_cost_tol;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--init" => {
                i += 1;
                init = match args.get(i).map(String::as_str) {
                    Some("odometry") => Init::Odometry,
                    Some("chordal") => Init::Chordal,
                    other => {
                        eprintln!("--init expects odometry|chordal, got {other:?}");
                        return ExitCode::from(2);
                    }
                };
            }
            "--solver" => {
                i += 1;
                method = match args.get(i).map(String::as_str) {
                    Some("lm") => Method::Lm,
                    Some("gn") => Method::Gn,
                    other => {
                        eprintln!("--solver expects lm|gn, got {other:?}");
                        return ExitCode::from(2);
                    }
                };
            }
            "--json" => json = true,
            "--parallel-factorization" => parallel_factorization = true,
            "--rel-tol" => {
                i += 1;
                rel_tol = match args.get(i).map(|s| s.parse::<f64>()) {
                    Some(Ok(x)) if x >= 0.0 => x,
                    other => {
                        eprintln!("--rel-tol expects a non-negative number, got {other:?}");
                        return ExitCode::from(2);
                    }
                };
            }
            a => pos.push(PathBuf::from(a)),
        }
        i += 1;
    }
    let [input, output] = pos.as_slice() else {
        eprintln!(
            "usage: g2o_solve IN.g2o OUT.g2o [--init odometry|chordal] [--solver lm|gn] [--rel-tol X] [--json] [--parallel-factorization]"
        );
        return ExitCode::from(2);
    };
    let options = SolverOptions {
        method,
        relative_cost_tol: rel_tol,
        parallel_factorization,
        verbose: std::env::var_os("SEACHANGE_GRAPH_VERBOSE").is_some(),
        ..SolverOptions::default()
    };
    match solve_g2o_with(input, output, init, &options) {
        Ok(r) => {
            if json {
                match serde_json::to_string(&r) {
                    Ok(s) => println!("{s}"),
                    Err(e) => {
                        eprintln!("{e}");
                        return ExitCode::FAILURE;
                    }
                }
            } else {
                println!("{r}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
