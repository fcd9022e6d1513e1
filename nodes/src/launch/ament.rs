//! Finding an installed package the way ROS 2 does, without ROS 2: the ament resource index
//! (`<prefix>/share/ament_index/resource_index/packages/<pkg>` in a prefix of
//! `AMENT_PREFIX_PATH`), and a launch file by name anywhere in the package's share directory,
//! as `ros2 launch PKG FILE` finds it.

use std::path::{Path, PathBuf};

/// The first prefix of `ament_prefix_path` (`AMENT_PREFIX_PATH`'s value, `:`-separated) in
/// whose resource index `package` is registered.
pub fn package_prefix(package: &str, ament_prefix_path: &str) -> Result<PathBuf, String> {
    let prefixes: Vec<&str> = ament_prefix_path
        .split(':')
        .filter(|p| !p.is_empty())
        .collect();
    if prefixes.is_empty() {
        return Err(format!(
            "package `{package}`: AMENT_PREFIX_PATH is empty (source the workspace's install/setup.bash)"
        ));
    }
    prefixes
        .iter()
        .map(PathBuf::from)
        .find(|p| {
            p.join("share/ament_index/resource_index/packages")
                .join(package)
                .is_file()
        })
        .ok_or_else(|| {
            format!(
                "package `{package}` not found in the ament index of AMENT_PREFIX_PATH ({})",
                prefixes.join(":")
            )
        })
}

/// `<prefix>/share/<package>`, as `$(find-pkg-share package)` resolves it.
pub fn package_share(package: &str, ament_prefix_path: &str) -> Result<PathBuf, String> {
    let share = package_prefix(package, ament_prefix_path)?
        .join("share")
        .join(package);
    if share.is_dir() {
        Ok(share)
    } else {
        Err(format!(
            "package `{package}` is registered but has no share directory {}",
            share.display()
        ))
    }
}

/// The file called `file_name` in `share` or below (the first in sorted order), as
/// `ros2 launch` looks for a launch file of a package.
pub fn find_in_share(share: &Path, file_name: &str) -> Result<PathBuf, String> {
    fn walk(dir: &Path, name: &str) -> Option<PathBuf> {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .ok()?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        if let Some(hit) = entries
            .iter()
            .find(|p| p.is_file() && p.file_name().is_some_and(|n| n == name))
        {
            return Some(hit.clone());
        }
        entries
            .iter()
            .filter(|p| p.is_dir())
            .find_map(|d| walk(d, name))
    }
    walk(share, file_name).ok_or_else(|| {
        format!(
            "no file `{file_name}` in the package's share directory {}",
            share.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn install(root: &Path, pkg: &str) -> PathBuf {
        let prefix = root.join(pkg);
        let index = prefix.join("share/ament_index/resource_index/packages");
        std::fs::create_dir_all(&index).unwrap();
        std::fs::write(index.join(pkg), "").unwrap();
        std::fs::create_dir_all(prefix.join("share").join(pkg).join("launch")).unwrap();
        prefix
    }

    #[test]
    fn a_package_is_found_in_the_first_prefix_that_registers_it() {
        let dir = tempfile::tempdir().unwrap();
        let a = install(dir.path(), "other");
        let b = install(dir.path(), "pe_hybrid");
        let path = format!("{}:{}", a.display(), b.display());
        assert_eq!(package_prefix("pe_hybrid", &path).unwrap(), b);
        assert_eq!(
            package_share("pe_hybrid", &path).unwrap(),
            b.join("share/pe_hybrid")
        );
        let err = package_prefix("missing_pkg", &path).unwrap_err();
        assert!(err.contains("missing_pkg") && err.contains(&a.display().to_string()));
        assert!(package_prefix("pe_hybrid", "")
            .unwrap_err()
            .contains("setup.bash"));
    }

    #[test]
    fn a_launch_file_is_found_below_the_share_directory_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let prefix = install(dir.path(), "pe_hybrid");
        let share = prefix.join("share/pe_hybrid");
        let file = share.join("launch/pe_arm.launch.yaml");
        std::fs::write(&file, "launch: []\n").unwrap();
        assert_eq!(find_in_share(&share, "pe_arm.launch.yaml").unwrap(), file);
        let err = find_in_share(&share, "nope.launch.yaml").unwrap_err();
        assert!(err.contains("nope.launch.yaml"));
    }
}
