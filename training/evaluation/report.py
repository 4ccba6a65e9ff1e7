"""The evaluation's report: ``results.json``, ``results.md`` (the paper's Tables 2-4 with its own
numbers beside ours, and the field's standard metrics), bar charts per metric and a strip of poses."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from mdot_live.core.motion import Motion
from training.evaluation import metrics as M
from training.evaluation.evaluate import EvalResult
from training.evaluation.sequences import EvalSequence

__all__ = ["PAPER", "PAPER_ROWS", "PROTOCOL_NOTES", "TABLE_STYLES", "paper_row_for", "write_report", "write_strip"]


# --------------------------------------------------------------------------- the report

PAPER_ROWS = ("Ground Truth", "Tang et al. (2018) [27]", "Ren et al. (2020) [23]", "Huang et al. (2021) [14]",
              "Ablation: WGAN", "Ablation: Remove GW", "MDOT-Net (Ours)")
PAPER: dict[str, dict[str, object]] = {
    # Table 2: FID (AGCN features), mean +- std
    "fid": {"Tang et al. (2018) [27]": (105.5, 17.2), "Ren et al. (2020) [23]": (67.0, 9.3),
            "Huang et al. (2021) [14]": (43.4, 7.5), "Ablation: WGAN": (49.3, 5.2),
            "Ablation: Remove GW": (32.4, 4.8), "MDOT-Net (Ours)": (25.6, 3.3)},
    # Table 3: diversity; multimodality rumba, cha-cha, tango, waltz, average
    "diversity": {"Ground Truth": 63.5, "Tang et al. (2018) [27]": 18.2, "Ren et al. (2020) [23]": 35.4,
                  "Huang et al. (2021) [14]": 34.7, "Ablation: WGAN": 41.5, "Ablation: Remove GW": 58.7,
                  "MDOT-Net (Ours)": 60.1},
    "multimodality": {"Tang et al. (2018) [27]": (13.2, 16.7, 14.8, 10.7, 13.9),
                      "Ren et al. (2020) [23]": (32.1, 30.5, 27.4, 25.9, 29.0),
                      "Huang et al. (2021) [14]": (28.9, 28.5, 31.9, 34.4, 30.9),
                      "Ablation: WGAN": (38.9, 46.5, 33.5, 35.4, 38.6),
                      "Ablation: Remove GW": (52.3, 55.4, 46.8, 50.7, 51.3),
                      "MDOT-Net (Ours)": (55.6, 59.7, 49.4, 48.8, 53.4)},
    # Table 4: beat matching (%), rumba, cha-cha, tango, waltz
    "beat_matching": {"Ground Truth": (65.1, 68.4, 62.4, 72.3), "Tang et al. (2018) [27]": (13.7, 11.2, 14.2, 16.9),
                      "Ren et al. (2020) [23]": (44.7, 40.2, 39.9, 50.7),
                      "Huang et al. (2021) [14]": (52.3, 46.5, 52.6, 58.2),
                      "Ablation: WGAN": (49.8, 49.4, 55.7, 58.8), "Ablation: Remove GW": (54.3, 60.2, 60.5, 64.3),
                      "MDOT-Net (Ours)": (63.2, 65.4, 64.7, 73.1)},
}
"""The paper's own numbers (MDOT-Net, Tables 2-4), shown beside ours for reference only."""
TABLE_STYLES = ("rumba", "cha-cha", "tango", "waltz")  # the paper's column order

BAR_METRICS = ("beat_matching", "beat_matching_minus_chance", "beat_align_score", "fid", "fid_k", "fid_g",
               "diversity", "multimodality", "pfc", "foot_skating_mps")


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return None if not np.isfinite(x) else round(float(x), 6)
    if isinstance(x, np.integer):
        return int(x)
    return x


def _fmt(v, digits: int = 1, scale: float = 1.0) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v * scale:.{digits}f}"


def _get(res: dict, metric: str, style: str = "all"):
    return res.get(metric, {}).get(style)


def _bar_charts(results: dict, out_dir: Path, prefix: str = "") -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    methods = list(results)
    for metric in BAR_METRICS:
        cols = [s for s in (*TABLE_STYLES, "all") if any(_get(results[m], metric, s) is not None for m in methods)]
        have = [m for m in methods if any(_get(results[m], metric, s) is not None for s in cols)]
        if not cols or not have:
            continue
        fig, ax = plt.subplots(figsize=(4.0 + 1.3 * len(cols), 3.6), dpi=110)
        width = 0.8 / len(have)
        for i, m in enumerate(have):
            vals = [_get(results[m], metric, s) for s in cols]
            errs = [_get(results[m], metric + "_std", s) for s in cols]
            ys = [np.nan if v is None else v for v in vals]
            es = None if all(e is None for e in errs) else [0 if e is None else e for e in errs]
            ax.bar(np.arange(len(cols)) + (i - (len(have) - 1) / 2) * width, ys, width, yerr=es, label=m,
                   capsize=2 if es else 0)
        if metric == "beat_matching":
            for j, s in enumerate(cols):
                ch = [_get(results[m], "beat_matching_chance", s) for m in have]
                ch = [c for c in ch if c is not None]
                if ch:
                    ax.hlines(np.mean(ch), j - 0.45, j + 0.45, colors="k", linestyles="dashed", lw=1)
        ax.set_xticks(np.arange(len(cols)), cols)
        ax.set_title(f"{prefix}{metric}" + (" (dashed: chance)" if metric == "beat_matching" else ""))
        ax.axhline(0, color="k", lw=0.5)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        path = out_dir / f"{prefix}bar_{metric}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def _strip_dances(ev: EvalResult, sequences: Sequence[EvalSequence]) -> tuple[str, list[tuple[str, np.ndarray]]]:
    """Seed-0 dance of every method on one test song (tango first, as the paper's Fig. 4)."""
    names = {d.sequence for ds in ev.dances.values() for d in ds}
    pick = None
    for style in ("tango", "waltz", "rumba", "cha-cha"):
        cands = [s for s in sequences if s.style == style and s.name in names]
        if cands:
            pick = cands[0].name
            break
    rows = []
    for method, ds in ev.dances.items():
        d = next((d for d in ds if d.sequence == pick and d.seed == 0 and not d.cross_style), None)
        if d is not None:
            rows.append((method, d))
    return pick, rows


def write_strip(ev: EvalResult, sequences: Sequence[EvalSequence], out_dir: Path, seconds: int = 8) -> Path | None:
    """``strip.png``: every method's dance on the same test song, poses at 1 s intervals from the
    same music time (the paper's Fig. 4), drawn by :func:`mdot_live.export.video.render_strip`."""
    from mdot_live.export.video import render_strip

    pick, rows = _strip_dances(ev, sequences)
    rows = [(m, d) for m, d in rows if d.motion is not None]
    if not rows:
        return None
    start_s = max(d.offset_s for _, d in rows)
    motions, titles = [], []
    for method, d in rows:
        k = int(round((start_s - d.offset_s) * d.motion.fps))
        n = int(seconds * d.motion.fps) + 1
        if k + 1 >= d.motion.num_frames:
            continue
        motions.append(Motion(d.motion.rotations[k:k + n], d.motion.root_translation[k:k + n], d.motion.fps))
        titles.append(f"{method} ({pick}, from {start_s:.1f} s)")
    return render_strip(out_dir / "strip.png", motions, titles, interval_s=1.0, max_poses=seconds)


def _beat_cell(res: dict, style: str) -> str:
    bm, ch = _get(res, "beat_matching", style), _get(res, "beat_matching_chance", style)
    if bm is None:
        return "–"
    return f"{bm * 100:.1f} / {ch * 100:.1f}"


def _markdown(ev: EvalResult, paper_rows: dict[str, str], header: str) -> str:
    R = ev.results
    L = [header, ""]
    gens = [m for m in R if not m.startswith("Ground truth") and "beat_matching" in R[m]]
    if gens:
        L += ["## The figure that matters: beat matching minus chance on music the generator never saw", "",
              "Percentage points, all styles pooled (test songs: the held-out split; new music: songs with no dance).",
              "", "| Method | test songs: ours / chance | minus chance | new music: ours / chance | minus chance |",
              "|---|---|---|---|---|"]
        for m in gens:
            nm = ev.new_music.get(m, {})
            L.append(f"| {m} | {_beat_cell(R[m], 'all')} | {_fmt(_get(R[m], 'beat_matching_minus_chance'), 1, 100)} | "
                     f"{_beat_cell(nm, 'all') if nm else '–'} | "
                     f"{_fmt(_get(nm, 'beat_matching_minus_chance'), 1, 100) if nm else '–'} |")
        L.append("")
    # Table 2
    L += ["## Table 2: FID (style-classifier features)", "",
          "Lower is better. Ours: mean ± std over trials; per-style FID on that style's clips only; "
          "style-wise: the mean of the per-style FIDs of the styles with test songs (the selection's criterion).", "",
          "| Method | FID | style-wise | rumba | cha-cha | tango | waltz | paper row | paper FID |",
          "|---|---|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        row = paper_rows.get(m, "")
        pf = PAPER["fid"].get(row)
        L.append(f"| {m} | {_fmt(_get(res, 'fid'))} ± {_fmt(_get(res, 'fid_std'))} | {_fmt(_get(res, 'fid_style_mean'))} | "
                 + " | ".join(_fmt(_get(res, 'fid', s)) for s in TABLE_STYLES)
                 + f" | {row or '–'} | {f'{pf[0]} ± {pf[1]}' if pf else '–'} |")
    # Table 3
    L += ["", "## Table 3: diversity and multimodality (mean pairwise classifier-feature distance)", "",
          "Higher is more varied. Paper's numbers in brackets (AGCN features: the scales differ).", "",
          "| Method | Diversity | MM rumba | MM cha-cha | MM tango | MM waltz | MM average |", "|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        if "diversity" not in res:
            continue
        row = paper_rows.get(m, "")
        pd, pm = PAPER["diversity"].get(row), PAPER["multimodality"].get(row)
        cells = [f"{_fmt(_get(res, 'diversity'), 2)}" + (f" [{pd}]" if pd else "")]
        for i, s in enumerate((*TABLE_STYLES, "all")):
            cells.append(_fmt(_get(res, "multimodality", s), 2) + (f" [{pm[i]}]" if pm else ""))
        L.append(f"| {m} | " + " | ".join(cells) + " |")
    # Table 4
    L += ["", "## Table 4: beat matching (%), ours / chance level", "",
          "Paper 5.6: speed minima within ±2 frames (25 fps) of a music beat, over all dance beats. "
          "Chance: the same dances against the music beats moved by a random fraction of their interval. "
          "Paper's numbers in brackets.", "",
          "| Method | rumba | cha-cha | tango | waltz | all | all minus chance |", "|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        if "beat_matching" not in res:
            continue
        pb = PAPER["beat_matching"].get(paper_rows.get(m, ""))
        cells = [_beat_cell(res, s) + (f" [{pb[i]}]" if pb else "") for i, s in enumerate(TABLE_STYLES)]
        cells.append(_beat_cell(res, "all"))
        cells.append(_fmt(_get(res, "beat_matching_minus_chance"), 1, 100))
        L.append(f"| {m} | " + " | ".join(cells) + " |")
    # Standard metrics
    L += ["", "## The field's standard metrics", "",
          "FID_k / FID_g: AIST++-style kinetic (72-d) and geometric (32-d) clip features, each dimension "
          "standardised by the training-split data's mean and std. Beat Align Score: Bailando form, "
          f"sigma = {M.BEAT_ALIGN_SIGMA_S:.2f} s ({M.BEAT_ALIGN_SIGMA_S * M.EVAL_FPS:.2f} frames at 25 fps), "
          f"dance beats from the speed smoothed by a {M.BEAT_ALIGN_SMOOTH_S:.3f} s Gaussian. PFC: EDGE's form "
          "(lower is better). Foot skating: horizontal speed of a foot within 5 cm of the local floor. "
          "Speed/accel p95 vs data: mean over joints of the method's 95th percentile over the data's.", "",
          "| Method | FID_k | FID_g | Beat Align | PFC | skate m/s | skate ratio | speed p95 vs data | accel p95 vs data |",
          "|---|---|---|---|---|---|---|---|---|"]
    for m, res in R.items():
        L.append(f"| {m} | {_fmt(_get(res, 'fid_k'))} ± {_fmt(_get(res, 'fid_k_std'))} | "
                 f"{_fmt(_get(res, 'fid_g'))} ± {_fmt(_get(res, 'fid_g_std'))} | {_fmt(_get(res, 'beat_align_score'), 3)} | "
                 f"{_fmt(_get(res, 'pfc'), 2)} | {_fmt(_get(res, 'foot_skating_mps'), 3)} | "
                 f"{_fmt(_get(res, 'foot_skating_ratio'), 3)} | {_fmt(_get(res, 'speed_p95_vs_data'), 2)} | "
                 f"{_fmt(_get(res, 'accel_p95_vs_data'), 2)} |")
    if ev.new_music:
        L += ["", f"## New music ({len(ev.info.get('new_music', [])) or 'songs'} songs with no dance; song i danced "
              f"in style i mod 4, {ev.info.get('seeds', '')} seeds each)", "",
              "Beat matching % / chance per style (of the dance), then all styles.", "",
              "| Method | rumba | cha-cha | tango | waltz | all | minus chance | vs annotated beats / chance | Beat Align | Diversity | MM average |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for m, res in ev.new_music.items():
            ann = _get(res, "beat_matching_annotated")
            ann_cell = (f"{ann * 100:.1f} / {_get(res, 'beat_matching_annotated_chance') * 100:.1f}"
                        if ann is not None else "–")
            L.append(f"| {m} | " + " | ".join(_beat_cell(res, st) for st in (*TABLE_STYLES, "all"))
                     + f" | {_fmt(_get(res, 'beat_matching_minus_chance'), 1, 100)} | {ann_cell} | "
                     f"{_fmt(_get(res, 'beat_align_score'), 3)} | {_fmt(_get(res, 'diversity'), 2)} | "
                     f"{_fmt(_get(res, 'multimodality'), 2)} |")
    return "\n".join(L) + "\n"


def write_report(ev: EvalResult, out_dir: str | Path, *, sequences: Sequence[EvalSequence],
                 paper_rows: dict[str, str] | None = None, header: str = "# Evaluation results",
                 notes: str = "") -> dict[str, Path]:
    """Write ``results.json``, ``results.md``, ``bar_*.png`` and ``strip.png`` under ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paper_rows = paper_rows or {}
    blob = {"results": ev.results, "new_music": ev.new_music, "info": ev.info, "paper_rows": paper_rows}
    (out / "results.json").write_text(json.dumps(_jsonable(blob), indent=1))
    paths = {"json": out / "results.json"}
    charts = _bar_charts(ev.results, out)
    if ev.new_music:
        charts += _bar_charts(ev.new_music, out, prefix="new_music_")
    strip = write_strip(ev, sequences, out)
    md = _markdown(ev, paper_rows, header)
    md += "\n## Plots\n\n" + "\n".join(f"![{p.stem}]({p.name})" for p in charts)
    if strip is not None:
        md += f"\n\n![poses at 1 s intervals]({strip.name})\n"
    if notes:
        md += "\n" + notes.rstrip() + "\n"
    (out / "results.md").write_text(md)
    paths["md"] = out / "results.md"
    if strip is not None:
        paths["strip"] = strip
    for c in charts:
        paths[c.stem] = c
    return paths


PAPER_ROW_BY_KEY = (("lstm", "Tang et al. (2018) [27]"), ("wgan", "Ablation: WGAN"), ("no_gw", "Ablation: Remove GW"),
                    ("nogw", "Ablation: Remove GW"), ("mdot", "MDOT-Net (Ours)"))


def paper_row_for(label: str) -> str:
    """The paper's row a method corresponds to, from its label or config name ('' if none)."""
    low = label.lower().replace("-", "_").replace(" ", "_")
    if low.startswith("ground_truth"):
        return "Ground Truth" if "train" not in low else ""
    for key, row in PAPER_ROW_BY_KEY:
        if key in low:
            return row
    return ""


PROTOCOL_NOTES = f"""## Protocol

- All metrics at 25 fps on global joint positions from forward kinematics of the canonical skeleton.
- Beat matching (paper 5.6): dance beats are the strict local minima of the mean joint speed (central
  differences, no smoothing); matched within ±2 frames (±{M.BEAT_TOLERANCE_S:.2f} s) of a music beat; ratio
  pooled over all dance beats of a style. Chance level: the same dance beats against the music beats moved
  by a random fraction of their own interval (20 stratified draws), which keeps tempo and destroys phase.
- Ground truth (re-timed) is on the beat by construction of the data preparation: an upper reference,
  not evidence. The figure that matters is a generator's beat matching minus chance on test music it
  never saw (and on new music).
- FID (eq. 11, squared mean term as in Heusel et al.): features of the style classifier (skeleton-graph
  CNN, 64-d penultimate features, no further normalisation) of clips of 100-250 frames, drawn style by
  style; reference: real clips of the training split. "Ground truth (train split)" is the reference
  against fresh clips of itself: the resampling floor.
- Diversity: 20 clips of the same length from different music (different songs or non-overlapping
  windows); multimodality: 5 dances (seeds) for the same music window; mean pairwise feature distance,
  20 trials. The paper's numbers come from AGCN features, so only orderings compare.
- Calibration rows (`--calibration`): the re-timed ground truth played at half speed, and with its
  limb motion about its mean pose halved. They show what each metric sees of a dance that is too slow
  or too stiff (e.g. the classifier FID hardly sees speed; FID_k does).
- A style with no test song is generated on every test song (its per-style entries use those dances;
  "all" columns, the pooled FIDs included, use only dances in the song's own style).
"""
