import numpy as np
from multiprocessing import Pool
from study import cls_fig3
us = np.round(np.arange(8.1533, 8.15381, 0.00002), 6)
jobs = [(0.3, 0.05, float(u), rt) for rt in (1e-10, 1e-12) for u in us]
if __name__ == "__main__":
    with Pool(2) as pool:
        res = pool.map(cls_fig3, jobs)
    for rt in (1e-10, 1e-12):
        line = "".join("S" if r[3] == "stick-slip" else ("." if r[3] == "slip" else "?") for j, r in zip(jobs, res) if j[3] == rt)
        print(f"rtol={rt:g}: {line}")
    print("u grid", us[0], "..", us[-1], "step 2e-5 (", len(us), "points);  S = stick-slip, . = slip")
