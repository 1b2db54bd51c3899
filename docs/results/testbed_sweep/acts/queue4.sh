cd /work/exp
bash e_data.sh || exit 1
while pgrep -f "run_study.py --preset learn" > /dev/null; do sleep 15; done
# E: same training as int3k but the observable expert's shards (dev curves on the observable dev shards)
sed -e 's#--dev_shards $S/dev_shards #--dev_shards $S/dev_shards_obs #' c_train.sh > c_train_obs.sh
bash c_train_obs.sh obs3k shards_obs 3000 && bash c_sr.sh obs3k
bash c_data.sh executed && bash c_train.sh exe3k shards_executed 3000 && bash c_sr.sh exe3k
