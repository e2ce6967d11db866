# Interleaved before/after runs of the speed benchmarks: before = /work/baseline (8052b92), after = /work/main
mkdir -p /tmp/inter; rm -f /tmp/inter/*
for round in 1 2; do
  for b in bench_train bench_pgsd_car bench_sde bench_primitives; do
    for tree in baseline main; do
      (cd /work/$tree && PYTHONPATH=/work/$tree /work/main/.venv/bin/python benchmarks/$b.py > /tmp/inter/$b.$tree.$round.txt 2>&1)
      echo "$round $b $tree $(date +%T)" >> /tmp/inter/log
    done
  done
done
