# the A/B timings: old (96dab80 in /tmp/fepg-before) and new (this tree) alternated 4x
for i in 1 2 3 4; do
  echo "old $(cd /tmp && PYTHONPATH=/tmp/fepg-before /work/main/.venv/bin/python /work/main/benchmarks/results/before_after_2026-12-23/ab_old.py.txt)"
  echo "new $(cd /tmp && PYTHONPATH=/work/main /work/main/.venv/bin/python /work/main/benchmarks/results/before_after_2026-12-23/ab_new.py.txt)"
done
