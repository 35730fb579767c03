#!/usr/bin/env bash
# Commanded walking on one GPU (prints numbers; writes everything under OUT, default out/command_walk):
#   train: the command task (`--task command`, residual PPO) over random soils, random ground (env.ground_ranges:
#          flat, slopes within +-8 deg, rough fields up to 3 cm RMS) and 3 pushes of 80 N per episode, one run per
#          seed of SEEDS (default "0 1 2"), all at once on the card (SEEDS=0 trains one seed alone), NUM_WORLDS
#          worlds each (default 4096), WALL seconds of training each (default 480; the evaluations of 256 worlds,
#          EVAL_SECONDS long (default 30), every EVAL_EVERY s (default 90) during training come on top of it) on the
#          condition EVAL_SET (--eval-set assignments; default: soft soil, flat, commands redrawn in [0.5, 1.5] m/s,
#          3 pushes of 80 N: the best checkpoint is the one that falls least there, and the curves' time to target
#          is that mix's; EVAL_SET="" evaluates the training env itself, with full pushes);
#          RESUME=1 continues the runs in OUT up to WALL seconds in all; INIT_FROM=CHECKPOINT starts each run from
#          that checkpoint's weights instead (a fine-tune: --init-from);
#   eval:  each run's best checkpoint, 256 randomised 30 s episodes per condition, in the groups of EVALS (default
#          "speeds grounds soils pushes pushes_com"): speeds, commanded 0.5 / 1.0 / 1.5 m/s on soft soil; at
#          1.0 m/s, grounds: slopes of +6 and -6 deg, rough ground of 2 cm at 0.5 m; soils: mid, lete_sand and
#          soft_half_kphi; pushes: soft soil with 3 pushes of 80 N at the torso; pushes_com: the same pushes at
#          the centre of mass (env.pushes.point=com); frontal (biped11's default): soft, mid and lete_sand at
#          1.0 m/s, flat; BATCH=1 runs each group's conditions at once in one env (warpbiped eval --batch);
#   study: the study's setup (torque actions, its observation and reward, alive bonus) trained WALL_STUDY seconds
#          (default 200) under the actuator model, and evaluated (10 m to succeed);
#   video: a GIF of the best seed (BEST, default 0) walking up a 6 deg slope at 1 m/s (biped11: on flat soft soil,
#          walk_3d.gif);
#   throughput: benchmarks/train_throughput.py on the training's env (SET included), NUM_WORLDS worlds, PPO:
#          THROUGHPUT_SECONDS (default 20) of env-only steps, then as long of training; its JSON line in
#          throughput.txt;
#   push:  each seed's best checkpoint pushed once per episode (benchmarks/push_response.py, 256 worlds of 8 s) at
#          60 and 80 N: falls per direction, joints at peak torque, and the traces' plot push_traces_seedK_F.png.
# ROBOT picks the robot (default biped7; biped11 for the frontal-plane biped with its free root: it trains with the
# fading training aid on the pelvis, env.assist, on flat ground without pushes, the conditions of its targets, and
# its in-training evaluation is soft soil at 1.0 m/s; its evaluations, without the aid, add the frontal block: peak
# roll and yaw, sideways drift).
# SET adds --set assignments to the training (e.g. SET="env.clock_action=0.5"; default none).
# PARTS names the parts to run (default "train eval"); each part reads what the earlier ones wrote under OUT.
# A SIGTERM or SIGINT to the script (e.g. from `timeout`) reaches every run it started: each training writes its
# checkpoint (continue with RESUME=1), and the script exits once they have.
# usage: OUT=out/command_walk [SEEDS="0 1 2"] [NUM_WORLDS=4096] [WALL=480] [RESUME=1 | INIT_FROM=CHECKPOINT]
#        [EVALS="speeds pushes"] [BATCH=1] [ROBOT=biped7]
#        [PARTS="train eval study video push throughput"] bash benchmarks/command_walk.sh
set -u
stop() {
  trap - TERM INT
  kill -TERM $(jobs -p) 2>/dev/null
  wait
  exit 143
}
trap stop TERM INT
OUT=${OUT:-out/command_walk}
SEEDS=${SEEDS:-0 1 2}
WALL=${WALL:-480}
WALL_STUDY=${WALL_STUDY:-200}
BEST=${BEST:-0}
ROBOT=${ROBOT:-biped7}
PARTS=${PARTS:-train eval}
mkdir -p "$OUT/runs" "$OUT/eval"
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
ENV_ARGS="--gait residual --task command --soil random --set env.soil_ranges.k_phi=50000,2000000
  --set env.ground_ranges.enabled=true --set env.pushes.count=3 --set env.pushes.force=80 --set env.robot=$ROBOT"
DEFAULT_EVAL_SET="env.soil=soft env.ground_ranges.enabled=false env.command.speed_range=0.5,1.5"
DEFAULT_EVALS="speeds grounds soils pushes pushes_com"
if [ "$ROBOT" = biped11 ]; then
  DEFAULT_EVALS=frontal
  ENV_ARGS="$ENV_ARGS --set env.assist.enabled=true --set env.ground_ranges.enabled=false --set env.pushes.count=0"
  DEFAULT_EVAL_SET="env.soil=soft env.command.speed_range=1.0,1.0"
fi
for assignment in ${SET:-}; do ENV_ARGS="$ENV_ARGS --set $assignment"; done
TASK="--algo ppo $ENV_ARGS"
E="--controller policy --episodes 256 --seconds 30 --seed 2 --device cuda:0 ${BATCH:+--batch}"
EVAL_SET=${EVAL_SET-$DEFAULT_EVAL_SET}
EVAL_ARGS=""; for assignment in $EVAL_SET; do EVAL_ARGS="$EVAL_ARGS --eval-set $assignment"; done

train() {
  for seed in $SEEDS; do
    warpbiped train $TASK --seed "$seed" --num-worlds "${NUM_WORLDS:-4096}" --eval-worlds 256 --eval-every-s "${EVAL_EVERY:-90}" \
      --eval-seconds "${EVAL_SECONDS:-30}" $EVAL_ARGS \
      --total-steps 2000000000 --set train.max_wall_s="$WALL" \
      --out "$OUT/runs/seed$seed" ${RESUME:+--resume} ${INIT_FROM:+--init-from "$INIT_FROM"} \
      >> "$OUT/train_seed$seed.log" 2>&1 &
  done
  wait
  tail -n 2 "$OUT"/train_seed*.log | cut -c1-400
}

declare -A GROUP=(
  [speeds]="--soil soft --ground flat --command 0.5 1.0 1.5"
  [grounds]="--soil soft --ground slope:6 slope:-6 rough:0.02:0.5 --command 1.0"
  [soils]="--soil mid lete_sand soft_half_kphi --ground flat --command 1.0"
  [pushes]="--soil soft --ground flat --command 1.0 --push 3 --push-force 80"
  [pushes_com]="--soil soft --ground flat --command 1.0 --push 3 --push-force 80 --push-point com"
  [frontal]="--soil soft mid lete_sand --ground flat --command 1.0"
)

evals() {
  for seed in $SEEDS; do
    for group in ${EVALS:-$DEFAULT_EVALS}; do
      [ -n "${GROUP[$group]:-}" ] || { echo "command_walk.sh: unknown group '$group' in EVALS" >&2; exit 2; }
      local o="$OUT/eval/seed${seed}_$group"
      warpbiped eval $E --checkpoint "$OUT/runs/seed$seed/checkpoints/best.pt" ${GROUP[$group]} --out "$o" \
        > "$o.log" 2>&1 &
    done
  done
  wait
  for log in "$OUT"/eval/*.log; do echo "== $log"; grep -A6 "^condition\|^gait" "$log" | cut -c1-260; done
}

study() {
  warpbiped train --algo ppo --gait off --set env.observation=study --set env.rewards.alive=1.0 \
    --set env.episode_seconds=10 --eval-worlds 256 --eval-every-s 60 --eval-seconds 30 --eval-distance 10 \
    --total-steps 2000000000 --set train.max_wall_s="$WALL_STUDY" --out "$OUT/runs/study" > "$OUT/train_study.log" 2>&1
  warpbiped eval $E --checkpoint "$OUT/runs/study/checkpoints/best.pt" --success-distance 10 \
    --out "$OUT/eval/study" > "$OUT/eval/study.log" 2>&1
  grep -A3 "^condition\|^gait" "$OUT/eval/study.log" | cut -c1-260
}

video() {
  local ground=slope:6 gif=walk_slope.gif
  [ "$ROBOT" = biped11 ] && ground=flat gif=walk_3d.gif
  warpbiped eval --controller policy --checkpoint "$OUT/runs/seed$BEST/checkpoints/best.pt" --soil soft \
    --ground $ground --command 1.0 --episodes 1 --seconds 12 --seed 2 --video "$OUT/$gif" \
    --video-view side+3d --out "$OUT/eval/video" > "$OUT/video.log" 2>&1
  tail -n 3 "$OUT/video.log"
}

push() {
  for seed in $SEEDS; do
    for force in 60 80; do
      python benchmarks/push_response.py --checkpoint "$OUT/runs/seed$seed/checkpoints/best.pt" --force $force \
        --worlds 256 --seconds 8 --after 3 --device cuda:0 --plot "$OUT/push_traces_seed${seed}_$force.png" \
        > "$OUT/push_response_seed${seed}_$force.txt" 2>&1 &
    done
  done
  wait
  tail -n 6 "$OUT"/push_response_seed*.txt
}

throughput() {
  ${PYTHON:-python} benchmarks/train_throughput.py --device cuda:0 --num-worlds "${NUM_WORLDS:-4096}" \
    --seconds "${THROUGHPUT_SECONDS:-20}" --algos ppo $ENV_ARGS > "$OUT/throughput.txt" 2>&1
  tail -n 1 "$OUT/throughput.txt" | cut -c1-1000
}

for part in $PARTS; do
  case $part in
    train) train ;;
    eval) evals ;;
    study) study ;;
    video) video ;;
    push) push ;;
    throughput) throughput ;;
    *)
      echo "command_walk.sh: unknown part '$part' in PARTS (choose from: train eval study video push throughput)" >&2
      exit 2
      ;;
  esac
done
