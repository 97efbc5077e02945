import sys
from study import bisect
from ref_sim import case_params, simulate
tsr = float(sys.argv[1])
def ss(tcr, u=7.4):
    r = simulate(case_params("fig3", u=u, Tsr=tsr, Tcr=tcr), T=200.0, rtol=1e-10)
    return r.classify(100.0, 200.0)[0] == "stick-slip"
lo, hi = bisect(ss, 0.05, 0.1, 1e-5)
print(f"Tsr={tsr}: u=7.4 stick-slip for Tcr < {lo:.5f}..{hi:.5f}")
for tcr in (1e-4, 0.001):
    print(f"  Tcr={tcr}: " + " ".join(simulate(case_params('fig3', u=u, Tsr=tsr, Tcr=tcr), T=200.0, rtol=1e-10).classify()[0] for u in (7.3, 7.4, 8.1, 8.3)))
