"""Writing the report: the page, its tables beside it, and the index of every report in a folder.

Everything written goes through a temporary file renamed into place, so a reader (or a killed build)
never leaves half a file; temporary files of dead builds are removed by the next build.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import jinja2
from markupsafe import Markup

from ..errors import ConfigError
from ..stats import p_text

TMP_SUFFIX = ".tmp"


def fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if abs(x) >= 1000 or x == int(x) and abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def mean_sd(row) -> Markup:
    """A table cell's "mean ± sd" on one line; a metric no session has a value of says so: "censored (n/n)" for the
    learning times (E_t, J_avg,t: no session reached the goal for good), "no value (n/n)" for the control metrics
    (k_g, e_g, the robustness means: the greedy policy reaches no goal); so does one of a single value (no spread)."""
    get = row.get if isinstance(row, dict) else lambda k: getattr(row, k, None)
    n, n_value = get("n"), get("n_value")
    if n_value == 0 and n:
        word = "censored" if get("metric") in (None, "E_t", "J_avg_t") else "no value"
        return Markup(f"{word} ({n}/{n})")
    if n_value == 1:  # one value has no spread: said, not "± n/a"
        return Markup('<span class="nowrap">{} (1 session: no spread)</span>').format(fmt(get("mean")))
    return Markup('<span class="nowrap">{} &plusmn; {}</span>').format(fmt(get("mean")), fmt(get("sd")))


def env() -> jinja2.Environment:
    e = jinja2.Environment(loader=jinja2.PackageLoader("ctrl_exp", "templates"),
                           autoescape=jinja2.select_autoescape(["html"]), undefined=jinja2.StrictUndefined)
    e.filters["fmt"] = fmt
    e.filters["p"] = p_text
    e.filters["mean_sd"] = mean_sd
    e.filters["peq"] = lambda p: p_text(p) if p_text(p).startswith(("<", "n/a")) else "= " + p_text(p)
    return e


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}{TMP_SUFFIX}")


def atomic_write(path: Path, content) -> None:
    """Write text, or call content(tmp_path), then rename into place: a reader never sees half a file."""
    tmp = _tmp_name(path)
    try:
        if callable(content):
            content(tmp)
        else:
            tmp.write_text(content, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise ConfigError("report_dir", str(path.parent), f"a writable folder with free space ({err.strerror})") \
            from None


def clean_stale(folder: Path) -> None:
    """Remove temporary files left by builds that were killed (their process is gone)."""
    if not folder.is_dir():
        return
    for tmp in folder.glob(f".*{TMP_SUFFIX}"):
        pid = tmp.name[: -len(TMP_SUFFIX)].rsplit(".", 1)[-1]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
        except PermissionError:
            pass


def check_dir(path: Path, name: str | None = None, results_dir: Path | None = None) -> None:
    """That the report can be written there, creating nothing: checked before a build draws anything. With name,
    that its page and folder can take that name; with results_dir, that the report stays out of the store."""
    try:
        if path.exists() and not path.is_dir():
            raise ConfigError("report_dir", str(path), "a folder (this is a file)")
        existing = next((p for p in (path, *path.absolute().parents) if p.exists()), None)
        if existing is None or not existing.is_dir():
            raise ConfigError("report_dir", str(path), f"a folder that can be created ({existing} is a file)")
        if not os.access(existing, os.W_OK):
            raise ConfigError("report_dir", str(path), f"a writable folder ({existing} is not writable)")
        if results_dir is not None:
            store, target = Path(results_dir).resolve(), path.resolve()
            if target == store or store in target.parents:
                raise ConfigError("report_dir", str(path), f"a folder outside the results store {results_dir} "
                                  "(a report written into it would become entries of the store)")
        if name is not None:
            if (path / name).exists() and not (path / name).is_dir():
                raise ConfigError("name", name, f"a name whose tables folder {path / name} can be made: it is a file")
            if (path / f"{name}.html").is_dir():
                raise ConfigError("name", name, f"a name whose page {path / name}.html can be written: it is a folder")
    except OSError as err:  # e.g. a path component longer than the file system allows
        raise ConfigError("report_dir", str(path), f"a usable path ({err.strerror})") from None


def prepare_dir(path: Path) -> Path:
    check_dir(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError("report_dir", str(path), f"a folder that can be created ({err.strerror})") from None
    if not os.access(path, os.W_OK):
        raise ConfigError("report_dir", str(path), "a writable folder")
    clean_stale(path)
    return path


def write_index(report_dir: Path) -> Path:
    reports = []
    for f in sorted(Path(report_dir).glob("*/report.json")):
        try:
            info = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(info, dict) and (Path(report_dir) / str(info.get("html", ""))).is_file():
            reports.append(info)
    reports.sort(key=lambda r: str(r.get("name")))
    page = Path(report_dir) / "index.html"
    atomic_write(page, env().get_template("index.html").render(reports=reports, claims=claims_side_by_side(
        report_dir, reports)))
    return page


def claims_side_by_side(report_dir: Path, reports: list[dict]) -> dict | None:
    """Claim x (report, table of claims) verdicts, when the index holds claims of more than one integrator: a
    column per table of each report that its page shows open (a report of a store with both integrators has one per
    integrator; an ablation's other groups are folded on its page, counted here), named by the report and the table's
    integrator, with its sizes where one report has two such tables of one integrator."""
    import pandas as pd
    frames = []
    for r in reports:
        f = Path(report_dir) / str(r["name"]) / "claims.csv"
        if f.is_file() and f.stat().st_size > 1:
            try:
                t = pd.read_csv(f, keep_default_na=False)
            except (OSError, ValueError):
                continue
            if {"id", "claim", "verdict", "integrator"} <= set(t.columns):
                frames.append(t.assign(report=r["name"], table=t["group"] if "group" in t.columns else 0))
    if not frames:
        return None
    df = pd.concat(frames, ignore_index=True)
    if df.integrator.nunique() < 2:
        return None
    # of each report, integrator and sizes the group its page shows open (the first): an ablation's or a tutor
    # study's other groups are on its page, folded there
    every = df.drop_duplicates(["report", "table"]).shape[0]
    if "sizes" in df:
        df = df[df.table == df.groupby(["report", "integrator", "sizes"]).table.transform("min")]
    folded = every - df.drop_duplicates(["report", "table"]).shape[0]
    tables = dict(list(df.groupby(["report", "table"], sort=False)))  # (report, its table) -> its rows

    def named(parts) -> dict:
        return {(r, g): f"{r} ({', '.join(parts(g, t))})" for (r, g), t in tables.items()}

    def alike(names: dict) -> bool:
        return len(set(names.values())) < len(names)

    def value_of(t, column: str) -> list:
        return [t[column].iloc[0]] if column in t else []

    # each table by its integrator, then its sizes where one report has two of one integrator (its place on the page
    # in a claims.csv without sizes)
    for parts in ((), ("sizes",)):
        shown = named(lambda g, t, parts=parts: [t.integrator.iloc[0], *(v for c in parts for v in value_of(t, c))])
        if not alike(shown):
            break
    else:
        shown = named(lambda g, t: [t.integrator.iloc[0], f"group {g}"])
    df["column"] = [shown[rt] for rt in zip(df.report, df.table)]
    columns = list(dict.fromkeys(df.column))
    rows = []
    for cid, part in df.groupby("id", sort=False):
        by = dict(zip(part.column, part.verdict))
        rows.append({"id": cid, "claim": part.claim.iloc[0], "verdicts": [by.get(c, "") for c in columns]})
    return {"columns": columns, "rows": rows, "folded": folded}
