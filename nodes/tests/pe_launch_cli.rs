//! `pe_launch` end to end without starting a node: a launch file found by package through
//! `AMENT_PREFIX_PATH` (as `ros2 launch PKG FILE`), `--print`, and its errors; and `--help`
//! of every executable the ROS 2 package installs.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fake install prefix holding pe_hybrid's launch file and params, as colcon installs them.
fn install(root: &Path) -> PathBuf {
    let prefix = root.join("install/pe_hybrid");
    let index = prefix.join("share/ament_index/resource_index/packages");
    std::fs::create_dir_all(&index).unwrap();
    std::fs::write(index.join("pe_hybrid"), "").unwrap();
    let share = prefix.join("share/pe_hybrid");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    std::fs::create_dir_all(share.join("launch")).unwrap();
    std::fs::copy(
        repo.join("launch_scripts/pe_arm.launch.yaml"),
        share.join("launch/pe_arm.launch.yaml"),
    )
    .unwrap();
    std::fs::create_dir_all(share.join("params")).unwrap();
    for f in std::fs::read_dir(repo.join("params")).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, share.join("params").join(f.file_name().unwrap())).unwrap();
        }
    }
    prefix
}

fn pe_launch(args: &[&str], ament_prefix_path: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pe_launch"))
        .args(args)
        .env("AMENT_PREFIX_PATH", ament_prefix_path)
        .output()
        .expect("pe_launch runs")
}

#[test]
fn a_launch_file_named_by_package_resolves_into_that_install() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = install(dir.path());
    let path = format!("/nonexistent:{}", prefix.display());
    let o = pe_launch(
        &["--print", "pe_hybrid", "pe_arm.launch.yaml", "record:=true"],
        &path,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let share = prefix.join("share/pe_hybrid");
    assert_eq!(
        out.lines().next().unwrap(),
        format!("# {}", share.join("launch/pe_arm.launch.yaml").display())
    );
    let commands: Vec<&str> = out.lines().skip(1).collect();
    // The four nodes and the recorder (record:=true).
    assert_eq!(commands.len(), 5, "{out}");
    for c in &commands {
        for file in c.split(' ').filter(|w| w.ends_with(".yaml")) {
            assert!(
                file.starts_with(&share.display().to_string()) && Path::new(file).is_file(),
                "{file} is not an installed file of {}",
                share.display()
            );
        }
    }
    assert!(commands.iter().any(|c| c.contains("/recorder --ros-args")));
}

#[test]
fn a_package_or_file_that_is_not_there_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = install(dir.path());
    let path = prefix.display().to_string();
    let o = pe_launch(&["--print", "other_pkg", "pe_arm.launch.yaml"], &path);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("`other_pkg`") && err.contains(&path), "{err}");
    let o = pe_launch(&["--print", "pe_hybrid", "nope.launch.yaml"], &path);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.launch.yaml"));
    let o = pe_launch(&["--print", "pe_hybrid", "pe_arm.launch.yaml"], "");
    assert!(String::from_utf8_lossy(&o.stderr).contains("AMENT_PREFIX_PATH is empty"));
}

#[test]
fn every_executable_answers_help_with_status_zero() {
    for (name, exe) in [
        ("planner", env!("CARGO_BIN_EXE_planner")),
        ("pam_converter", env!("CARGO_BIN_EXE_pam_converter")),
        ("motor_stabilizer", env!("CARGO_BIN_EXE_motor_stabilizer")),
        ("plant_bridge", env!("CARGO_BIN_EXE_plant_bridge")),
        ("recorder", env!("CARGO_BIN_EXE_recorder")),
        ("pe_request", env!("CARGO_BIN_EXE_pe_request")),
        ("pe_plan", env!("CARGO_BIN_EXE_pe_plan")),
        ("pe_launch", env!("CARGO_BIN_EXE_pe_launch")),
        ("pe_bag", env!("CARGO_BIN_EXE_pe_bag")),
        ("pe_watch", env!("CARGO_BIN_EXE_pe_watch")),
        ("pe_identify", env!("CARGO_BIN_EXE_pe_identify")),
        ("pe_lifecycle", env!("CARGO_BIN_EXE_pe_lifecycle")),
        ("pe_board_emulator", env!("CARGO_BIN_EXE_pe_board_emulator")),
    ] {
        let o = Command::new(exe).arg("--help").output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(o.status.success(), "{name} --help: {:?}: {text}", o.status);
        assert!(
            text.to_lowercase().contains("usage"),
            "{name} --help: {text}"
        );
    }
}

#[test]
fn pe_bag_typehash_prints_the_hash_bags_record() {
    let o = Command::new(env!("CARGO_BIN_EXE_pe_bag"))
        .args([
            "typehash",
            "std_msgs/msg/Header",
            "pe_hybrid_msgs/msg/PamState",
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(
        lines[0],
        "std_msgs/msg/Header RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
    );
    assert!(lines[1].starts_with("pe_hybrid_msgs/msg/PamState RIHS01_"));
    let o = Command::new(env!("CARGO_BIN_EXE_pe_bag"))
        .args(["typehash", "foo_msgs/msg/Bar"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("foo_msgs/msg/Bar"));
}
