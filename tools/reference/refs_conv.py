import json
from ref_sim import Sim, case_params
keys = ("max_wb", "min_wb", "mean_wb", "stick_frac", "period", "n_stick_onsets", "n_switches",
        "first_bit_breakaway", "first_bit_stick", "mean_wr")
out = {}
for label, name, kw in (("fig3_u7.4", "fig3", dict(u=7.4, Tsr=0.3, Tcr=0.05)), ("fig4_1", "fig4-1", {})):
    for rtol, atol, ms in ((1e-8, 1e-10, 1.0), (1e-10, 1e-12, 1.0), (1e-12, 1e-14, 1.0), (1e-12, 1e-14, 0.01)):
        sim = Sim(case_params(name, **kw), rtol=rtol, atol=atol, max_step=ms)
        m = sim.run(200.0).bit_metrics(100.0, 200.0)
        d = {k: float(m[k]) for k in keys}
        out[f"{label} rtol={rtol} atol={atol} max_step={ms}"] = d
        print(label, rtol, atol, ms, " ".join(f"{k}={d[k]!r}" for k in keys), "nfev", sim.nfev, flush=True)
json.dump(out, open("refs_conv.json", "w"), indent=1)
