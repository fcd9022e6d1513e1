# Sourced by the tests that watch the nodes' memory.
#   rss_sampler START   (in the background, its output redirected): every 10 s, one line
#                       `SECONDS NODE KB` per node of the global associative array PID (node
#                       name -> pid), SECONDS counted from START (a value of $SECONDS)
rss_sampler() {
  local start=$1 t n rss
  while :; do
    t=$((SECONDS - start))
    for n in "${!PID[@]}"; do
      rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/${PID[$n]}/status" 2>/dev/null)
      [ -n "$rss" ] && echo "$t $n $rss"
    done
    sleep 10
  done
}
