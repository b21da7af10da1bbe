#!/usr/bin/env bash
# One GPU session's work, in parts, each under its own time limit; everything goes to $OUT.
# Usage (on the GPU machine, after installing the MuJoCo wheels):
#   bash benchmarks/gpu_session.sh bench-train   # env throughput, lift + approach, full pick
#   bash benchmarks/gpu_session.sh study         # the thesis study (one sweep command)
#   bash benchmarks/gpu_session.sh perf          # sweep scaling, train throughput, time to 95%
#   bash benchmarks/gpu_session.sh cache         # time to 95% twice: what the compile cache saves
#   bash benchmarks/gpu_session.sh code-study    # the thesis-code study (issue 12), resumable:
#                                                # run again until its summary has every member
#   bash benchmarks/gpu_session.sh precision     # the precision study's kept program on MJX
#                                                # (issue 35 part 4), resumable on a warm machine
#   bash benchmarks/gpu_session.sh precision-seeds  # issue 32: the kept program's seeds 5-9 on
#                                                # the host's CPU threads (C engine), resumable
#   bash benchmarks/gpu_session.sh place-study   # issue 34: the place study (5 seeds, baselines)
#                                                # on the host's CPU threads (C engine), resumable
#   bash benchmarks/gpu_session.sh finger-study  # issue 33: the thesis code's lift trained at
#                                                # its finger-link point (C engine), resumable
#   bash benchmarks/gpu_session.sh protocol-lift LIMIT SEEDS PLATFORM
#                                                # issue 33: the lift under the thesis's own
#                                                # protocol (C engine; TD3 on gpu or cpu),
#                                                # resumable on a warm machine
#   bash benchmarks/gpu_session.sh verdict-search LIMIT STUDY VERDICT_DIR [verdict args]
#                                                # a verdict's searches (C engine) on the host's
#                                                # threads, resumable batch by batch; its
#                                                # folder (search.json) comes back in $OUT
#   bash benchmarks/gpu_session.sh verdict LIMIT STUDY VERDICT_DIR [verdict args]
#                                                # the whole verdict there (searches left, then
#                                                # the judging); its folder comes back in $OUT
#   bash benchmarks/gpu_session.sh verdict-search-mjx LIMIT STUDY VERDICT_DIR [verdict args]
#                                                # the same searches in MJX on the GPU (each
#                                                # choice records its engine)
#   bash benchmarks/gpu_session.sh lift-video    # train lift_vic, evaluate it, render its GIF,
#                                                # then training throughput at 4096 envs
#   bash benchmarks/gpu_session.sh law-switch    # issue 20: the arm model's law inputs against
#                                                # MJX's, and env/raw mjx.step on the new path
#   bash benchmarks/gpu_session.sh peers BUDGET TRAINER:SETTING:SEED ...
#                                                # issue 35 part 3: the peers on MJX, judged in
#                                                # MJX; resumable (results/peers_mjx travels)
set -u
out=${OUT:-results/gpu}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv | tee -a "$out/gpu.txt"
date -u | tee -a "$out/gpu.txt"
quiet() { grep -v -i warp; }
verdict_run() {  # LIMIT STUDY DIR [verdict args]: a verdict, then its folder back in $OUT
    local limit=$1 study=$2 dir=$3
    shift 3
    timeout "$limit" python3 -m vicjax.verdict "$study" --out "$dir" "$@" 2>&1 | quiet \
        | tee -a "$out/verdict.log" | tail -60
    cp "$dir"/* "$out/"
}
host_sweep() {  # PLATFORM LIMIT NAME CONFIG [sweep args]: a sweep with the C engine on the
    # host's threads and its networks on PLATFORM's JAX (cpu, or "" for the GPU) in /tmp/NAME,
    # which a warm machine keeps, so the next call resumes it; its small files come back as
    # $OUT/NAME.tar.gz (the partial checkpoint stays)
    local platform=$1 limit=$2 name=$3 config=$4
    shift 4
    JAX_PLATFORMS=$platform timeout "$limit" python3 -m vicjax.sweep --config "$config" "$@" \
        --out "/tmp/$name" --resume 2>&1 | quiet | tee -a "$out/$name.log" | tail -30
    tar -czf "$out/$name.tar.gz" --exclude=partial -C /tmp "$name"
}
cpu_sweep() {  # LIMIT NAME CONFIG: as the studies ran (CPU JAX)
    host_sweep cpu "$@"
}
case "${1:-bench-train}" in
lift-video)
    # the README's GIF and curves: a trained lift, rendered with the GPU's EGL
    timeout 300 python3 -m vicjax.train --config experiments/lift_vic.toml --out /tmp/lift \
        2>&1 | quiet | tee "$out/train_lift.log" | grep -v "^\[" ; tail -3 "$out/train_lift.log"
    MUJOCO_GL=egl timeout 120 python3 -m vicjax.evaluate /tmp/lift --episodes 4096 --video \
        --video-episodes 2 --out /tmp/lift_eval 2>&1 | quiet
    cp /tmp/lift/metrics.csv /tmp/lift/curves.png "$out/" 2>/dev/null
    cp /tmp/lift_eval/eval.json /tmp/lift_eval/episodes.gif /tmp/lift_eval/stiffness.png \
        "$out/" 2>/dev/null
    timeout 200 python3 benchmarks/train_throughput.py --envs 4096 \
        --out "$out/train_throughput.json" 2>&1 | quiet | tail -4
    ;;
law-switch)
    timeout 300 python3 benchmarks/law_inputs.py --envs 4096 16384 \
        --out "$out/law_inputs.json" 2>&1 | quiet | tee "$out/law_inputs.log"
    timeout 260 python3 benchmarks/env_throughput.py --envs 4096 16384 \
        --interface torque admittance --compile-threads 12 --out "$out/env_throughput.json" \
        2>&1 | quiet | tee "$out/env_throughput.log"
    ;;
bench-train)
    timeout 230 python3 benchmarks/env_throughput.py --envs 1024 4096 16384 \
        --interface torque admittance --out "$out/env_throughput.json" 2>&1 | quiet \
        | tee "$out/bench.log"
    # the two trainings share the GPU (their compiles overlap on the CPU cores)
    export XLA_PYTHON_CLIENT_MEM_FRACTION=0.45
    timeout 240 python3 -m vicjax.train --config experiments/lift_vic.toml --out /tmp/lift \
        > "$out/train_lift.log" 2>&1 &
    timeout 240 python3 -m vicjax.train --config experiments/approach_vic.toml \
        --out /tmp/approach > "$out/train_approach.log" 2>&1
    wait
    for r in lift approach; do
        mkdir -p "$out/$r"
        cp /tmp/$r/metrics.csv /tmp/$r/eval.json /tmp/$r/config.toml "$out/$r/" 2>/dev/null
        tail -4 "$out/train_$r.log" | quiet
    done
    unset XLA_PYTHON_CLIENT_MEM_FRACTION
    timeout 100 python3 -m vicjax.pick --approach /tmp/approach --lift /tmp/lift \
        --episodes 4096 --out "$out/pick.json" 2>&1 | quiet | tail -3
    # issue 14: why the greedy approach does worse than the exploring one
    timeout 90 python3 benchmarks/greedy_diagnostics.py /tmp/approach --episodes 4096 \
        --out "$out/approach/greedy_diagnostics.json" 2>&1 | quiet | tail -8
    timeout 60 python3 -m vicjax.evaluate /tmp/lift --episodes 4096 --out "$out/lift_eval" \
        2>&1 | quiet | tail -2
    ;;
study)
    # the machine hands back only a few files: the study's folder travels as one archive
    timeout "${2:-560}" python3 -m vicjax.sweep --config experiments/thesis_study.toml \
        --out /tmp/thesis_study 2>&1 | quiet | tee "$out/study.log" | tail -40
    tar -czf "$out/thesis_study.tar.gz" -C /tmp thesis_study
    ;;
code-study)
    # a resumable study: its folder under results/ travels with the working tree, so the
    # next call goes on with the programs not yet done
    timeout "${2:-540}" python3 -m vicjax.sweep --config experiments/thesis_code_study.toml \
        --out results/thesis_code_study_mjx --resume 2>&1 | quiet \
        | tee -a "$out/thesis_code_study_mjx.log" | tail -40
    tar -czf "$out/thesis_code_study_mjx.tar.gz" results/thesis_code_study_mjx
    ;;
precision)
    # the precision study's kept program (torque vic, rich_error, 5 seeds) in MJX, as it ran
    # on 2026-12-22 (results/precision_lift_mjx): the study lives in /tmp, which a warm
    # machine keeps between calls, and only its small files come back (the partial
    # TrainState, replay buffers included, is 160 MB); call again until summary.csv is written
    timeout "${2:-540}" python3 -m vicjax.sweep \
        --config results/precision_lift/try_error_obs/config.toml --set 'env.engine="mjx"' \
        --out /tmp/plm --resume 2>&1 | quiet | tee -a "$out/precision_lift_mjx.log" | tail -40
    tar -czf "$out/precision_lift_mjx.tar.gz" --exclude=partial -C /tmp plm
    ;;
precision-seeds)
    # the C engine and CPU JAX as the study ran, on the host's 16 threads (480 s of training on
    # 2026-12-22): the first call stops before the judging, the next one finishes it
    JAX_PLATFORMS=cpu timeout "${2:-540}" python3 -m vicjax.sweep \
        --config results/precision_lift/try_error_obs/config.toml \
        --set 'sweep.seeds=[5,6,7,8,9]' --set train.baselines=false --out /tmp/pls --resume \
        2>&1 | quiet | tee -a "$out/seeds59.log" | tail -30
    tar -czf "$out/seeds59.tar.gz" --exclude=partial -C /tmp pls
    ;;
finger-study)
    # issue 33: the thesis code's lift trained where its code measures (experiments/
    # thesis_code_finger.toml) on the host's 16 threads
    cpu_sweep "${2:-540}" thesis_code_finger experiments/thesis_code_finger.toml
    ;;
protocol-lift)
    # issue 33: the lift under the thesis's own protocol (experiments/thesis_code_protocol_lift.toml)
    # for the seeds given (LIMIT SEEDS PLATFORM, e.g. 540 0,1,2 gpu): the C engine on the host's
    # threads, TD3 on the GPU (gpu) or on CPU JAX (cpu); in /tmp, which a warm machine keeps,
    # so the next call with the same seeds resumes it
    seeds=${3:-0,1,2}
    platform=""
    [ "${4:-gpu}" = cpu ] && platform=cpu
    host_sweep "$platform" "${2:-540}" "protocol_lift_${seeds//,/}" \
        experiments/thesis_code_protocol_lift.toml --set "sweep.seeds=[$seeds]"
    ;;
verdict-search)
    shift
    JAX_PLATFORMS=cpu verdict_run "$@" --search-only
    ;;
verdict)
    # a whole verdict (the searches left, then the judging) on the host's threads
    shift
    JAX_PLATFORMS=cpu verdict_run "$@"
    ;;
verdict-search-mjx)
    shift
    verdict_run "$@" --search-only --search-engine mjx
    ;;
place-study)
    # the place study as its config runs it on the host's 16 threads; a call that stops
    # before the judging is resumed by the next on the same warm machine
    cpu_sweep "${2:-540}" place experiments/place_study.toml
    ;;
precision-torque)
    # the precision study's torque vic members alone (5 seeds, 200 iterations), for a short call
    timeout "${2:-330}" python3 -m vicjax.sweep --config experiments/precision_lift_study.toml \
        --set 'sweep.variants=[{name="torque-vic","env.controller"="vic"}]' \
        --set train.iterations=200 --set train.baseline_grid=7 \
        --out results/precision_lift/torque 2>&1 | quiet \
        | tee "$out/precision_torque.log" | tail -40
    tar -czf "$out/precision_torque.tar.gz" results/precision_lift/torque
    ;;
perf)
    timeout 150 python3 benchmarks/sweep_scaling.py --out "$out/sweep_scaling.json" 2>&1 \
        | quiet | tee "$out/sweep_scaling.log"
    # 16384 worlds alone: it took 120 s with its 90 s of compile on an H100 (2026-12-22)
    for n in 4096 16384; do
        timeout 330 python3 benchmarks/train_throughput.py --envs $n \
            --out "$out/train_throughput_$n.json" 2>&1 | quiet | tee "$out/train_throughput_$n.log"
    done
    timeout 240 python3 benchmarks/time_to_success.py --out "$out/time_to_success.json" 2>&1 \
        | quiet | tee "$out/time_to_success.log"
    # issue 15: where the admittance env's time goes, against raw mjx.step on the same motion
    # one law a call's part: each takes 150-200 s on an H100 (2026-12-22)
    for law in thesis_text thesis_code; do
        timeout 300 python3 benchmarks/admittance_profile.py --envs 4096 --law $law \
            --out "$out/admittance_profile_$law.json" 2>&1 | quiet
    done
    ;;
peers)
    # the judge's baselines once (in MJX, on the judge's 1024 episodes), then each run asked
    # for that is not yet in results/peers_mjx (it travels with the tree between calls)
    dest=results/peers_mjx
    budget=${2:-240}
    shift 2
    [ -f "$dest/baselines.json" ] || timeout 300 python3 benchmarks/peers.py baselines \
        --engine mjx --out "$dest" 2>&1 | quiet | tee -a "$out/peers_mjx.log"
    for run in "$@"; do
        IFS=: read -r trainer setting seed <<< "$run"
        [ -f "$dest/runs/$trainer-$setting-s$seed/run.json" ] && continue
        timeout $((budget + 300)) python3 benchmarks/peers.py train "$trainer" "$setting" \
            "$seed" --budget "$budget" --engine mjx --out "$dest" 2>&1 | quiet \
            | tee -a "$out/peers_mjx.log" | tail -4
    done
    tar -czf "$out/peers_mjx.tar.gz" "$dest"
    ;;
cache)
    # the same programs twice in two processes, with one persistent compilation cache: the
    # second run's compile_s is what the cache leaves of the first's
    rm -rf /tmp/jax_cache
    for run in cold warm; do
        timeout 270 python3 benchmarks/time_to_success.py --seeds 0 --cache /tmp/jax_cache \
            --out "$out/time_to_success_$run.json" 2>&1 | quiet \
            | tee "$out/time_to_success_$run.log"
    done
    ;;
esac
ls "$out"
