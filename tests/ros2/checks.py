"""The verdict lines the tests/ros2 checkers print, which run_ros2.sh counts: "ok NAME", or
"FAIL NAME: why", then indented details.

  from checks import report, exit_code
"""
_results = []


def report(name, why, *details):
    """One check's verdict: passed when `why` is empty."""
    _results.append(not why)
    print(f"ok {name}" if not why else f"FAIL {name}: {why}", flush=True)
    for d in details:
        print(f"    {d}", flush=True)


def exit_code():
    """0 when every check reported so far passed, 1 otherwise."""
    return 0 if all(_results) else 1
