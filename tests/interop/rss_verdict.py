"""Judges the nodes' resident memory over a run.

    rss_verdict.py RSS_FILE NODES AFTER_S JUDGE_FROM_S

RSS_FILE has lines `SECONDS NODE KB` (a sampler's output). For each node it prints the RSS at
the start, at AFTER_S seconds, at the end, and the growth from the first sample at AFTER_S on to
the last. When the run lasted JUDGE_FROM_S seconds or more, it fails (exit 1, `soak: FAIL
memory: ...`) if a node grew by more than 2048 kB, or if not all NODES nodes were sampled.
"""

import sys

LIMIT_KB = 2048


def main():
    path, nodes, after_s, judge_from_s = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    by = {}
    for line in open(path):
        f = line.split()
        if len(f) == 3:
            by.setdefault(f[1], []).append((int(f[0]), int(f[2])))
    last_t = max((s[-1][0] for s in by.values()), default=0)
    bad = []
    for n, s in sorted(by.items()):
        after = [kb for t, kb in s if t >= after_s]
        if not after:
            print("memory %s: %d kB (no sample after %d s)" % (n, s[-1][1], after_s))
            continue
        g = s[-1][1] - after[0]
        print(
            "memory %s: %d kB at start, %d kB at %d s, %d kB at the end, growth after %d s: %d kB (max %d kB)"
            % (n, s[0][1], after[0], after_s, s[-1][1], after_s, g, max(kb for _, kb in s))
        )
        if g > LIMIT_KB:
            bad.append("%s grew %d kB after the first %d s (%d -> %d kB)" % (n, g, after_s, after[0], s[-1][1]))
    if len(by) != nodes:
        bad.append("RSS of %d nodes sampled, %d running" % (len(by), nodes))
    if last_t < judge_from_s:
        print("(memory not judged: the run lasted %d s, under %d s)" % (last_t, judge_from_s))
    elif bad:
        print("soak: FAIL memory: " + "; ".join(bad))
        sys.exit(1)


if __name__ == "__main__":
    main()
