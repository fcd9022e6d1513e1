"""Checks a pe_hybrid install the way ROS 2's tools find it: through ament_index_python, with
the install's AMENT_PREFIX_PATH (source its setup.bash first).

  check_install.py --executables "planner pam_converter ..."

Checks, one line each, "ok NAME" or "FAIL NAME: why":
  index            pe_hybrid and pe_hybrid_msgs are registered packages (ament resource index)
  package_xml      share/pe_hybrid/package.xml names pe_hybrid, format 3, depends on pe_hybrid_msgs
  executables      every executable of the crate is in lib/pe_hybrid, is executable and answers
                   --help (what `ros2 run pe_hybrid EXE` starts)
  launch_file      pe_arm.launch.yaml is in share/pe_hybrid (where `ros2 launch pe_hybrid
                   pe_arm.launch.yaml` looks), and every file it names through
                   $(find-pkg-share pe_hybrid) is installed, for each value of its `plant` choice
  interfaces       share/pe_hybrid_msgs has each .msg/.srv with its .idl and .json type
                   description, and the generated Python module imports
Exit code 0 when every check passed.
"""
import argparse
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

from ament_index_python.packages import (PackageNotFoundError, get_package_prefix,
                                         get_package_share_directory, get_packages_with_prefixes)

from checks import exit_code, report

# The values of the launch file's `plant` argument (its description names them).
PLANTS = ("sim", "hardware", "emulator")

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--executables", required=True,
                    help="space-separated: every executable the crate builds (cargo metadata)")
    ap.add_argument("--interfaces", default="",
                    help="space-separated interface files of pe_hybrid_msgs, e.g. msg/PamState.msg")
    a = ap.parse_args()

    pkgs = get_packages_with_prefixes()
    missing = [p for p in ("pe_hybrid", "pe_hybrid_msgs") if p not in pkgs]
    report("index", f"not registered: {missing}" if missing else "",
           *(f"{p}: {pkgs[p]}" for p in ("pe_hybrid", "pe_hybrid_msgs") if p in pkgs))
    try:
        prefix = get_package_prefix("pe_hybrid")
        share = get_package_share_directory("pe_hybrid")
    except PackageNotFoundError as e:
        report("package_xml", f"pe_hybrid not found: {e}")
        return 1

    why = []
    try:
        root = ET.parse(os.path.join(share, "package.xml")).getroot()
        if root.get("format") != "3":
            why.append(f"format {root.get('format')}, not 3")
        if root.findtext("name") != "pe_hybrid":
            why.append(f"name {root.findtext('name')!r}")
        deps = {e.text for e in root if e.tag in ("depend", "build_depend", "exec_depend")}
        if "pe_hybrid_msgs" not in deps:
            why.append("no dependency on pe_hybrid_msgs")
        if root.findtext("export/build_type") != "ament_cmake":
            why.append(f"build_type {root.findtext('export/build_type')!r}")
    except (OSError, ET.ParseError) as e:
        why.append(str(e))
    report("package_xml", "; ".join(why), os.path.join(share, "package.xml"))

    lib = os.path.join(prefix, "lib", "pe_hybrid")
    why = []
    for exe in a.executables.split():
        path = os.path.join(lib, exe)
        if not os.path.isfile(path):
            why.append(f"{exe}: not installed ({path})")
        elif not os.access(path, os.X_OK):
            why.append(f"{exe}: not executable")
        else:
            r = subprocess.run([path, "--help"], capture_output=True, timeout=20)
            if r.returncode != 0:
                why.append(f"{exe} --help: exit {r.returncode}: {r.stderr.decode()[-200:]!r}")
    extra = sorted(set(os.listdir(lib)) - set(a.executables.split())) if os.path.isdir(lib) else []
    report("executables", "; ".join(why), f"{lib}: {len(a.executables.split())} expected",
           *([f"also installed (not built by the crate): {extra}"] if extra else []))

    why, details = [], []
    found = [os.path.join(d, f) for d, _, fs in os.walk(share) for f in fs if f == "pe_arm.launch.yaml"]
    if not found:
        why.append(f"no pe_arm.launch.yaml under {share}")
    else:
        text = open(found[0]).read()
        details.append(found[0])
        for rel in sorted(set(re.findall(r"\$\(find-pkg-share pe_hybrid\)/((?:[^\"\s$]|\$\(var \w+\))+)", text))):
            names = [rel]
            if "$(var plant)" in rel:
                names = [rel.replace("$(var plant)", c) for c in PLANTS]
            for n in names:
                if "$(" in n:
                    continue
                if not os.path.isfile(os.path.join(share, n)):
                    why.append(f"the launch file names $(find-pkg-share pe_hybrid)/{n}, not installed")
                else:
                    details.append(f"found {n}")
    report("launch_file", "; ".join(why), *details)

    why = []
    try:
        mshare = get_package_share_directory("pe_hybrid_msgs")
        for f in a.interfaces.split():
            base = os.path.splitext(f)[0]
            for ext in (os.path.splitext(f)[1], ".idl", ".json"):
                if not os.path.isfile(os.path.join(mshare, base + ext)):
                    why.append(f"missing {base + ext}")
        import pe_hybrid_msgs.msg  # noqa: F401  the generated Python module, built by rosidl
        import pe_hybrid_msgs.srv  # noqa: F401
        import pe_hybrid_msgs.action  # noqa: F401
    except (PackageNotFoundError, ImportError) as e:
        why.append(f"{type(e).__name__}: {e}")
    report("interfaces", "; ".join(why), f"{len(a.interfaces.split())} interface files")
    return exit_code()


if __name__ == "__main__":
    sys.exit(main())
