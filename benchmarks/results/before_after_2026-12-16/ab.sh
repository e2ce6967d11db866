for i in 1 2 3 4; do
  echo "old train $(cd /tmp && PYTHONPATH=/work/baseline /work/main/.venv/bin/python ab_train.py.txt)"
  echo "new train $(cd /tmp && /work/main/.venv/bin/python ab_train.py.txt)"
  echo "old car $(cd /tmp && PYTHONPATH=/work/baseline /work/main/.venv/bin/python ab_car_old.py.txt | tr '\n' ' ')"
  echo "new car $(cd /tmp && /work/main/.venv/bin/python ab_car_new.py.txt | tr '\n' ' ')"
done
