//! Writes quadtwin's viewer layout for the given drones as a Rerun blueprint file.
//!
//! ```sh
//! cargo run -p quadtwin-blueprints --example write_rbl -- \
//!     viewer-blueprints/quadtwin-4-drones.rbl uav1,uav2,uav3,uav4
//! ```
//!
//! (The same as `quadtwin blueprint --out FILE --drones uav1,uav2,...`.)

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out, drones] = args.as_slice() else {
        eprintln!("usage: write_rbl OUT.rbl DRONE[,DRONE...]");
        return ExitCode::from(2);
    };
    let names: Vec<&str> = drones.split(',').filter(|n| !n.is_empty()).collect();
    match quadtwin_blueprints::write_rbl(&PathBuf::from(out), &names) {
        Ok(()) => {
            println!("wrote {out} for {}", names.join(", "));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
