#!/usr/bin/env bash
# The logger's CPU per period and the lockstep loop's throughput, for two
# builds run in turn: logger_cost.sh BEFORE_SUPERVISOR AFTER_SUPERVISOR
# [ROUNDS] [CONFIG]. Each run is `supervisor run CONFIG --mode lockstep`;
# the CPU figures come from the processes' reports in the run directory.
set -euo pipefail
before=${1:?the supervisor binary of the build before}
after=${2:?the supervisor binary of the build after}
rounds=${3:-5}
config=${4:-configs/paper-7.3-adaptive.toml}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for i in $(seq "$rounds"); do
  for build in before after; do
    bin=$before; [ "$build" = after ] && bin=$after
    "$bin" run "$config" --mode lockstep --out "$out/$build" --json --no-report > "$out/summary.json" 2>/dev/null
    python3 - "$out/summary.json" "$build" <<'PY'
import json, os, sys
s = json.load(open(sys.argv[1]))
d = s["run_dir"]
def cpu(role):
    r = json.load(open(os.path.join(d, f"{role}.report.json")))
    return r["cpu_user_s"] + r["cpu_system_s"]
logs = sum(os.path.getsize(os.path.join(d, f)) for f in os.listdir(d) if f.endswith((".csv", ".mcap")))
print(f"{sys.argv[2]:6s} logger {cpu('logger') * 1e6 / s['steps']:6.2f} us/period  "
      f"stages {sum(cpu(r) for r in ('plant', 'estimator', 'controller')):.3f} s  "
      f"periods/s {s['pipeline']['periods_per_second']:6.0f}  lost {s['pipeline']['samples_lost']}  "
      f"digest {s['trajectory_digest']}  log files {logs} B")
PY
  done
done
