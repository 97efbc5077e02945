set -x
python3 study.py ucrit 0.3 0.05 > ucrit_0.3_0.05.txt 2>&1 &
python3 study.py fig4 > fig4.txt 2>&1
wait
python3 ucrit_quick.py 4.0 0.05 > uc_4_005.txt 2>&1 &
python3 ucrit_quick.py 0.3 0.01 > uc_03_001.txt 2>&1
wait
python3 tcr_max.py 0.3 > tcrmax_03.txt 2>&1 &
python3 tcr_max.py 4.0 > tcrmax_4.txt 2>&1
wait
python3 ucrit_quick.py 0.3 0.05 600 > uc_long.txt 2>&1 &
python3 refs_conv.py > refs_conv.txt 2>&1
python3 study.py refs 0.3 0.05 > refs.txt 2>&1
wait
python3 study.py timing 0.3 0.05 > timing.txt 2>&1
python3 study.py grid > grid.txt 2>&1
python3 -c "import study; study.uscan(0.3,0.05,7.2,8.5,131)" > uscan_0.3_0.05.txt 2>&1
echo DONE
