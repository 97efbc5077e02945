from multiprocessing import Pool
from ref_sim import Sim, case_params
def f(a):
    u, rtol, atol, ms = a
    r = Sim(case_params("fig3", u=u, Tsr=0.3, Tcr=0.05), rtol=rtol, atol=atol, max_step=ms).run(200.0)
    c, m = r.classify()
    # minimum bit speed over slip phases after t=20 (grazing diagnostic)
    mins = [w for t, w in r.extrema if t > 20 and w < 1.0]
    return (u, rtol, atol, ms, c, round(m["stick_frac"], 4), m["last_switch"], min(mins) if mins else None)
if __name__ == "__main__":
    jobs = [(u, rt, at, ms) for u in (8.15346, 8.1535, 8.15354, 8.15358, 8.1536, 8.15362)
            for rt, at, ms in ((1e-10, 1e-12, 0.05), (1e-12, 1e-12, 0.05), (1e-12, 1e-14, 0.05), (1e-13, 1e-15, 0.02))]
    with Pool(2) as p:
        for r in p.map(f, jobs):
            print(r)
