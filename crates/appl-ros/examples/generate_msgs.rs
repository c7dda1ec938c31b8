//! Regenerates `src/msgs.rs`, the ROS 1 message types the bridge uses, from the .msg/.srv files
//! of Debian's ROS packages (`ros-std-msgs`, `ros-geometry-msgs`, `ros-sensor-msgs`,
//! `ros-nav-msgs`, `libdynamic-reconfigure-config-init-mutex-dev`) with roslibrust's codegen.
//! The output is committed so that building the bridge needs no ROS installation.
//!
//! `cargo run -p appl-ros --features ros --example generate_msgs [-- SHARE_DIR]` (default
//! `/usr/share`).

fn main() {
    let share = std::env::args().nth(1).unwrap_or_else(|| "/usr/share".into());
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/msgs.rs");
    match appl_ros::msggen::generate(std::path::Path::new(&share)) {
        Ok(text) => {
            std::fs::write(&out, text).unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));
            println!("wrote {}", out.display());
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
