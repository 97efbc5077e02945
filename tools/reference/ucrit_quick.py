import sys
from study import bisect, is_ss
tsr, tcr = float(sys.argv[1]), float(sys.argv[2])
T = float(sys.argv[3]) if len(sys.argv) > 3 else 200.0
from ref_sim import case_params, simulate
def ss(u):
    p = case_params("fig3", u=u, Tsr=tsr, Tcr=tcr)
    r = simulate(p, T=T, rtol=1e-10)
    return r.classify(T - 100.0, T)[0] == "stick-slip"
lo1, hi1 = bisect(ss, 7.3, 7.4, 1e-5)
lo2, hi2 = bisect(ss, 8.1, 8.3, 1e-5)
print(f"Tsr={tsr} Tcr={tcr} T={T}: lower u_c in [{lo1:.6f},{hi1:.6f}] (u_c-Tcr={0.5*(lo1+hi1)-tcr:.6f}); upper u_c in [{lo2:.6f},{hi2:.6f}] (u_c-Tcr={0.5*(lo2+hi2)-tcr:.6f})")
