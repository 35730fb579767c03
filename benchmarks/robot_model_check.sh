#!/usr/bin/env bash
# The robot model's GPU checks in one run (prints numbers; writes everything under OUT, default out/robot_model):
#   1. env throughput on soft soil at 4096 and 16384 worlds: the model as it is, and with the actuator envelope and
#      the earth pressure switched off; with OLD=<path of an older checkout> (installed with pip install --target
#      OLD_SITE, or importable as it is) also that code's benchmark, twice (before and after, to show the drift);
#   2. the committed checkpoints re-evaluated: 256 randomised 30 s episodes each, before (ideal actuator, no earth
#      pressure) and after (the defaults);
#   3. the soft-soil residual PPO walker trained under our soil law and Chrono's (WALL seconds each, sharing the
#      card; the evaluations every 30 s during training come on top of WALL), each best checkpoint evaluated under
#      both laws.
# PARTS names the parts to run, of "bench eval laws" (the default: all three, in that order).
# usage: OUT=out/robot_model [OLD=../old OLD_SITE=/tmp/site_old] [WALL=150] [PARTS="bench eval laws"] bash benchmarks/robot_model_check.sh
set -u
OUT=${OUT:-out/robot_model}
WALL=${WALL:-150}
PARTS=${PARTS:-bench eval laws}
mkdir -p "$OUT/eval" "$OUT/runs"
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
B="--device cuda:0 --worlds 4096 16384 --seconds 2 --soils soft"
OFF="--set env.terrain.earth_pressure=false --set env.actuator.model=ideal"
E="--controller policy --episodes 256 --seconds 30 --seed 2 --device cuda:0"

bench() {
  old() {  # OLD's code installed at OLD_SITE (pip install --target), which comes first on its PYTHONPATH
    [ -n "${OLD:-}" ] && (cd "$OLD" && PYTHONPATH="${OLD_SITE:+$OLD_SITE:}${PYTHONPATH:-}" \
      python benchmarks/env_throughput.py $B) >> "$OUT/bench_old.jsonl"
  }
  old
  python benchmarks/env_throughput.py $B $OFF > "$OUT/bench_off.jsonl"
  python benchmarks/env_throughput.py $B > "$OUT/bench_on.jsonl"
  old
  cut -c1-250 "$OUT"/bench_*.jsonl
}

check() {  # name checkpoint [eval flags...]: before and after, one after the other
  local name=$1 checkpoint=$2
  shift 2
  warpbiped eval $E --checkpoint "$checkpoint" $OFF --out "$OUT/eval/${name}_before" "$@" > "$OUT/eval_${name}_before.log" 2>&1
  warpbiped eval $E --checkpoint "$checkpoint" --out "$OUT/eval/${name}_after" "$@" > "$OUT/eval_${name}_after.log" 2>&1
}
evals() {
  check soft_seed0 docs/results/runs/ppo_residual_soft_seed0/checkpoint.pt &
  check random_seed1 docs/results/runs/ppo_residual_random_kphi5e4_seed1/checkpoint.pt --soil soft lete_sand &
  check study_alive docs/results/runs/ppo_study_torque_alive/checkpoint.pt --success-distance 10 &
  wait
  tail -n 7 "$OUT"/eval_*.log | cut -c1-220
}

laws() {
  local T="--algo ppo --gait residual --seed 0 --eval-worlds 256 --eval-every-s 30 --eval-seconds 30 --eval-distance 25"
  for law in warpbiped chrono; do
    warpbiped train $T --set train.max_wall_s="$WALL" --set env.terrain.soil_law=$law --out "$OUT/runs/$law" \
      > "$OUT/train_$law.log" 2>&1 &
  done
  wait
  for law in warpbiped chrono; do
    for on in warpbiped chrono; do
      warpbiped eval $E --checkpoint "$OUT/runs/$law/checkpoints/best.pt" --set env.terrain.soil_law=$on \
        --out "$OUT/eval/trained_${law}_on_$on" > "$OUT/eval_trained_${law}_on_$on.log" 2>&1 &
    done
  done
  wait
  tail -n 7 "$OUT"/eval_trained_*.log | cut -c1-220
}

for part in $PARTS; do
  case $part in
    bench) bench ;;
    eval) evals ;;
    laws) laws ;;
    *) echo "robot_model_check.sh: unknown part '$part' in PARTS (choose from: bench eval laws)" >&2; exit 2 ;;
  esac
done
