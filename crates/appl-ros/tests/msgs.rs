//! The committed `src/msgs.rs` is what roslibrust's codegen makes of the installed Debian ROS
//! packages' .msg/.srv files today (so a change of those definitions, and so of their MD5 sums,
//! cannot go unnoticed). Without the packages it says why and passes, except under
//! `APPL_REQUIRE_ROS=1` (set by `.ci/run`, which installs them).
#![cfg(feature = "ros")]

#[test]
fn the_generated_messages_are_current() {
    let share = std::path::Path::new("/usr/share");
    let missing: Vec<String> = appl_ros::msggen::INTERFACES
        .iter()
        .map(|(package, kind, name)| share.join(package).join(kind).join(format!("{name}.{kind}")))
        .filter(|p| !p.is_file())
        .map(|p| p.display().to_string())
        .collect();
    if !missing.is_empty() {
        let why = format!("ROS interface files are missing: {}", missing.join(", "));
        assert!(std::env::var_os("APPL_REQUIRE_ROS").is_none(), "APPL_REQUIRE_ROS is set but {why}");
        eprintln!("skipping: {why}");
        return;
    }
    let generated = appl_ros::msggen::generate(share).unwrap();
    let committed = include_str!("../src/msgs.rs");
    assert!(
        generated == committed,
        "src/msgs.rs is stale: run `cargo run -p appl-ros --features ros --example generate_msgs`"
    );
}
