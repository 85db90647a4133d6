#!/usr/bin/env bash
# The GPU measurements in one prepared run, for a machine with a GPU (at
# most about 8 minutes): the GPU tests with ACTIVESENSE_REQUIRE_GPU=1,
# `activesense bench --backends cpu,gpu --json`, and criterion's gpu rows,
# written to one report.
#
#   benches/device.sh prepare      # with the Rust toolchain: builds into .device/
#   benches/device.sh run [OUT]    # on the GPU machine: OUT/report.md (default device-report/)
#
# `run` prepares first where .device/ is missing and cargo is present (a
# machine with its own toolchain). A lent device has no toolchain: prepare
# here, then carry .device/ and, where the device lacks the Vulkan loader,
# .gl/ (its .deb files, fetched as docs/performance.md says), and run from
# the repository root. Each step has its own time limit, so a slow or hung
# step costs its limit and the report still comes back.
set -uo pipefail
cd "$(dirname "$0")/.."
dir=.device

prepare() {
  set -e
  mkdir -p "$dir"
  cargo build --release --locked --bin activesense
  cp target/release/activesense "$dir/activesense"
  # The test and bench binaries, as cargo names them (its "Executable" lines).
  local tests bench
  tests=$(cargo test --release --locked --no-run --test integration 2>&1 |
    sed -n 's|.*Executable tests/integration/main.rs (\(.*\))|\1|p')
  bench=$(cargo bench --locked --no-run 2>&1 | sed -n 's|.*Executable benches/timings/main.rs (\(.*\))|\1|p')
  [ -n "$tests" ] && [ -n "$bench" ] || { echo "device.sh: cargo printed no test or bench binary" >&2; exit 1; }
  cp "$tests" "$dir/integration"
  cp "$bench" "$dir/timings"
  # Debug symbols off: what travels to a lent device is limited in size.
  strip "$dir/activesense" "$dir/integration" "$dir/timings" 2>/dev/null || true
  ls -l "$dir"
  set +e
}

# `step NAME SECONDS COMMAND…`: runs COMMAND under a time limit, its output
# into OUT/NAME.log, and notes in the report how it ended and how long it took.
step() {
  local name=$1 limit=$2
  shift 2
  local start=$SECONDS
  timeout "$limit" "$@" >"$out/$name.log" 2>&1
  local rc=$?
  local how="exit $rc"
  [ "$rc" -eq 124 ] && how="stopped at its limit of $limit s"
  echo "- \`$name\`: $how, $((SECONDS - start)) s" >>"$out/report.md"
  return $rc
}

run() {
  out="${1:-device-report}"
  mkdir -p "$out"
  if [ ! -x "$dir/activesense" ]; then
    command -v cargo >/dev/null || { echo "device.sh: no $dir/activesense and no cargo: run 'prepare' first" >&2; exit 1; }
    prepare
  fi
  # The Vulkan loader, where the machine has none (the .deb files in .gl/).
  if ! ldconfig -p 2>/dev/null | grep -q libvulkan && ls .gl/*.deb >/dev/null 2>&1; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
  if [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
  fi
  export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
  XDG_RUNTIME_DIR="$(mktemp -d)"
  export XDG_RUNTIME_DIR
  {
    echo "# activesense on a GPU: device report"
    echo
    echo "$(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
    echo
    echo '```'
    (nvidia-smi -L 2>/dev/null || echo "no nvidia-smi")
    (lscpu 2>/dev/null | grep -E '^(Model name|CPU\(s\))' || true)
    "$dir/activesense" devices 2>&1
    echo '```'
    echo
    echo "## Steps"
    echo
  } >"$out/report.md"
  step tests 180 env ACTIVESENSE_REQUIRE_GPU=1 "$dir/integration" gpu:: table_problems_on_the_gpu
  step bench 120 "$dir/activesense" bench --backends cpu,gpu --json
  step criterion 150 "$dir/timings" --bench '/gpu$' --warm-up-time 1 --measurement-time 2
  {
    echo
    echo "## GPU tests"
    echo
    echo '```'
    grep -E '^test |^test result|GPU tests run on|panicked' "$out/tests.log" | tail -40
    echo '```'
    echo
    echo "## activesense bench --backends cpu,gpu (JSON in bench.log)"
    echo
    echo '```'
    cat "$out/bench.log"
    echo '```'
    echo
    echo "## criterion, gpu rows (median of each)"
    echo
    echo '```'
    grep -E '^[a-z_0-9]+/gpu|time:' "$out/criterion.log"
    echo '```'
  } >>"$out/report.md"
  echo "report: $out/report.md"
}

case "${1:-run}" in
  prepare) prepare ;;
  run) run "${2:-device-report}" ;;
  *) echo "usage: benches/device.sh prepare | run [OUT]" >&2; exit 2 ;;
esac
