# Interleaved before/after runs of the speed benchmarks: before = /tmp/fepg-before (96dab80,
# `git worktree add /tmp/fepg-before 96dab80`), after = /work/main; each script run from its
# own tree (the old scripts call the old API), old then new, in one session.
out=${1:-/tmp/inter}; mkdir -p "$out"; rm -f "$out"/*
for round in 1 2; do
  for b in "bench_train.py" "bench_pgsd_car.py" "bench_pgsd_arm.py --quick" "bench_family.py --quick --jobs 2" "bench_sde.py" "bench_primitives.py"; do
    name=$(echo "$b" | cut -d' ' -f1 | sed 's/.py//')
    for tree in /tmp/fepg-before /work/main; do
      tag=$([ "$tree" = /work/main ] && echo new || echo old)
      start=$(date +%s.%N)
      (cd $tree && PYTHONPATH=$tree /work/main/.venv/bin/python benchmarks/$b > "$out/$name.$tag.$round.txt" 2>&1)
      echo "$round $name $tag $(echo "$(date +%s.%N) - $start" | bc) s $(date +%T)" >> "$out/log"
    done
  done
done
