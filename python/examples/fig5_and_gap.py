"""The paper's Fig. 5 (mse against rate: Monte Carlo with 95 % CIs, DP dashed) and the exact gap to the optimum."""
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import voi


def rows(frame: pd.DataFrame, name: str) -> pd.DataFrame:
    """The rows of one policy; every periodic one (labelled "periodic" or "periodic:P[:OFFSET]") for "periodic"."""
    policy = frame["policy"].astype(str)
    return frame[policy.str.startswith("periodic") if name == "periodic" else policy == name]


paper, thetas, periods = voi.System.preset("paper"), [0.03 * i for i in range(11)], range(2, 8)
dp = voi.compare(paper, thetas, policies=["optimal", "voip", "aoi", "age_optimal"]).to_pandas()
dp = pd.concat([dp, voi.compare(paper, 0.0, policies=[f"periodic:{p}" for p in periods]).to_pandas()])
runs: list[dict[str, Any]] = [voi.simulate(paper, p, theta=t, trials=1000, seed=2024) for p in ("optimal", "voip", "aoi") for t in thetas]
mc = pd.json_normalize(runs + [voi.simulate(paper, "periodic", period=p, trials=1000, seed=2024) for p in periods])
fig, (ax, gx) = plt.subplots(1, 2, figsize=(12, 4.8))
for i, name in enumerate(["optimal", "voip", "aoi", "periodic"]):
    d, m = rows(dp, name).sort_values("rate"), rows(mc, name)

    def err(k: str) -> Any:
        return np.abs(np.vstack(m[f"ci95.{k}"].tolist()).T - m[k].to_numpy())

    ax.errorbar(m["rate"], m["mse"], xerr=err("rate"), yerr=err("mse"), fmt="o", ms=4, color=f"C{i}", label=f"{name}: Monte Carlo")
    ax.plot(d["rate"], d["mse"], "--", color=f"C{i}", label=f"{name}: DP")
ax.set(xlabel="transmission rate (sends per step)", ylabel="mse per step", title="Fig. 5: estimation error against rate")
ax.legend(fontsize=8)
for i, name in enumerate(["voip", "aoi", "age_optimal"]):
    d = rows(dp, name)
    gx.plot(d["theta"], 100 * d["gap"], "o-", color=f"C{i + 1}", label=name)
gx.set(xlabel="transmission cost θ", ylabel="gap to the optimum (%)", title="Exact suboptimality gap")
gx.legend()
fig.tight_layout()
fig.savefig("fig5_and_gap.png", dpi=120)
aperiodic = dp[~dp["policy"].astype(str).str.startswith("periodic")]
print(aperiodic.pivot(index="theta", columns="policy", values="total_cost").round(5))
