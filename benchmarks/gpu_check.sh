#!/usr/bin/env bash
# Issue 12's GPU check: +exp=paper end to end (cold, then warm), the benchmark on one device, and
# the 100,000-run stream, in one short run on a machine with one GPU. Its Python must already
# have JAX with CUDA, NumPy, pandas, pyarrow, SciPy, statsmodels and matplotlib (the lent
# machines' image does); Hydra, OmegaConf and flatbuffers may travel as wheels in .whl/
# (docs/PERFORMANCE.md, "A GPU check, prepared"). Everything it prints goes to $OUT/log.txt too
# (default gpu_check/).
#
#   bash benchmarks/gpu_check.sh                # the whole check
#   SCALE=quick bash benchmarks/gpu_check.sh    # 5 seeds x 200 episodes: a dry run, on a CPU too
set -uo pipefail
out=${OUT:-gpu_check}
mkdir -p "$out"
log=$out/log.txt
: > "$log"
if compgen -G ".whl/*.whl" > /dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/gpu_check_site .whl/*.whl || exit 1
  export PYTHONPATH=/tmp/gpu_check_site
fi
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} PYTHONUNBUFFERED=1

say() { echo "$*" | tee -a "$log"; }
timed() {  # timed LABEL COMMAND...: runs it, its output to $out/LABEL.txt, its wall time to the log
  local label=$1 start end
  shift
  start=$(date +%s.%N)
  "$@" > "$out/$label.txt" 2>&1
  local rc=$?
  end=$(date +%s.%N)
  say "$label: $(python3 -c "print(f'{$end - $start:.1f}')") s wall, exit $rc"
  tail -n 3 "$out/$label.txt" | tee -a "$log"
}

if [ "${SCALE:-full}" = quick ]; then
  size=(runs.seeds=5 runs.episodes=200) bench=(--quick) stream=(--stream 2000 --episodes 200)
else
  size=() bench=() stream=(--stream 100000)
fi
say "machine: $(nvidia-smi -L 2>/dev/null | head -n 1 || echo 'no nvidia-smi')"
python3 -c 'import jax, jaxlib; print("jax", jax.__version__, "jaxlib", jaxlib.__version__, jax.devices())' 2>&1 | tee -a "$log"

cache=/tmp/gpu_check_cache
rm -rf "$cache" /tmp/gpu_check_stream "$out"/paper_*
for pass in cold warm; do  # cold: an empty compile cache; warm: the same command again
  timed "paper_$pass" python3 -m mtjax.sweep +exp=paper "${size[@]}" \
    "runs.compile_cache=$cache" "hydra.run.dir=$out/paper_$pass"
done
timed bench python3 -m benchmarks --studies drift bias --devices 1 --numpy-runs 5 \
  --threads "$(nproc)" "${bench[@]}"
# A block of 25,000 runs: on a GPU a block's runs step as one group, so bigger blocks pay.
timed stream python3 -m benchmarks "${stream[@]}" --block 25000 --out /tmp/gpu_check_stream
rm -rf /tmp/gpu_check_stream
