"""One HTML page of a results folder (docs/analysis.md, "Report"): every table and figure the
config plans, grouped by experiment, each with our caption and the paper's where it reproduces a
paper figure (tables/paper/captions.yaml), the claims verdicts, the config, and the provenance
of the runs (code commits, package versions, devices). What the plan names but the folder lacks
is marked missing, never left out, so the paper config without its grid shows the plan.

Self-contained: the figures are embedded as PNG data, the tables inlined, so the page opens from
the file system with no server and no network (links to the PDFs and CSVs are relative). A small
inline script checks the page itself in the browser (every image decoded, every table has rows,
no script error) and writes the result into <pre id="selftest">, which the CI browser test reads.
"""
from __future__ import annotations

import base64
import html
import json
import os
import re
from collections import Counter
from pathlib import Path

import yaml

from algorithms.stages import recorded_state

from .io import read_bytes, write_text

KIND_CAPTIONS = {
    "results": "Mean ± std over seeds of the evaluation return at each step (best in bold); "
               "missing runs, budgets and divergence are named in the cell.",
    "results_vs_paper": "Our results beside the paper's table, with the differences.",
    "runtime": "Wall-clock, throughput, projected hours and peak memory per variant, at the "
               "widths and batch they were measured at.",
    "mechanism": "EBP's Q-CVAE against its actor: max − actor target-Q, anchor-beats-actor, "
                 "latent use, returns and cost, with 95% intervals over seeds.",
    "mechanism_vs_default": "Each EBP reading minus the default reading on the same task and "
                            "seeds: the mechanism's numbers and P(return higher), 95% "
                            "intervals over seeds.",
    "learning_curves": "Evaluation return vs environment step, mean over seeds with a ±0.5 std "
                       "band (the paper's convention).",
    "ablation": "The ablation's variants on its tasks, mean over seeds with a ±0.5 std band.",
    "toy_profile": "ToyEnv: the learned Q(s, π(s)) over the state space, with the true reward.",
    "q_values": "Target-Q of the Q-CVAE's H samples (max, mean) and of the actor's action vs step.",
    "mechanism_figure": "EBP's mechanism diagnostics vs step (docs/ebp.md).",
    "probability_of_improvement": "rliable: P(target > baseline) per suite, 95% stratified-"
                                  "bootstrap intervals; a diamond marks each point estimate.",
    "aggregate_metrics": "rliable: median, IQM and mean of normalised scores per suite.",
    "performance_profiles": "rliable: fraction of runs above each normalised score, per suite.",
    "sample_efficiency": "rliable: IQM of normalised scores vs environment step per suite, 95% "
                         "stratified-bootstrap intervals.",
    "hyperparameters": "Every hyperparameter of every algorithm, generated from the registry, with "
                       "its valid range.",
    "settings": "What ran: per variant of the config, every setting as its runs' run.json "
                "recorded it (the config's resolved value for a run not made yet); a setting "
                "on which its runs differ lists each value with its number of runs.",
    "claims": "The paper's claims as computed verdicts (docs/claims.md): each with its n and "
              "interval method, 'inconclusive (3 seeds < 5)' below the minimum of evidence, "
              "'supported at 10K (paper: 2M)' from runs short of the paper's step, the paper's "
              "number inside or outside our interval, and what would decide it.",
}

SELFTEST = """
<script>
window.__errors = [];
window.addEventListener('error', function (e) { window.__errors.push(String(e.message)); });
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var broken = images.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var tables = Array.prototype.slice.call(document.querySelectorAll('table'));
  var empty = tables.filter(function (t) { return t.querySelectorAll('tbody tr').length === 0; });
  document.getElementById('selftest').textContent = JSON.stringify({
    images: images.length, broken_images: broken.map(function (i) { return i.alt; }),
    tables: tables.length, empty_tables: empty.map(function (t) { return t.id; }),
    errors: window.__errors});
});
</script>
"""

STYLE = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;margin-top:2em}h3{font-size:1.05em}
table{border-collapse:collapse;font-size:0.8em;margin:0.5em 0}td,th{border:1px solid #ddd;
padding:2px 6px}th{background:#f3f3f3}figure{margin:1em 0}img{max-width:100%}
.caption{color:#444;font-size:0.9em}.paper{color:#555;font-style:italic;font-size:0.85em}
.missing{color:#b22222}.note{background:#fff8e1;padding:0.4em;font-size:0.85em}
nav a{margin-right:1em}pre{background:#f7f7f7;padding:0.6em;overflow-x:auto;font-size:0.8em}
"""


def markdown_to_html(text: str, table_id: str) -> str:
    """The suite's Markdown tables (pipe tables, then notes) as HTML; other lines as text.
    Several tables of one file get ids table_id, table_id-2, ..."""
    out, rows, in_table, count = [], [], False, [0]

    def cells(line):
        return [c.strip().replace("**", "") for c in line.strip().strip("|").split(" | ")]

    def flush():
        if rows:
            head, body = rows[0], [r for r in rows[2:]]
            count[0] += 1
            tid = table_id if count[0] == 1 else f"{table_id}-{count[0]}"
            out.append(f'<table id="{html.escape(tid)}"><thead><tr>'
                       + "".join(f"<th>{html.escape(c)}</th>" for c in head)
                       + "</tr></thead><tbody>"
                       + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r)
                                 + "</tr>" for r in body) + "</tbody></table>")
            rows.clear()

    for line in text.splitlines():
        if line.startswith("|"):
            rows.append(cells(line))
            in_table = True
            continue
        if in_table:
            flush()
            in_table = False
        if line.strip():
            out.append(f'<p class="note">{html.escape(line)}</p>')
    flush()
    return "\n".join(out)


# The paper's captions are LaTeX source (tables/paper/captions.yaml): their few constructs are
# turned into Unicode and HTML here, so a reader sees ±, not $\pm$. Commands not listed keep
# their name without the backslash (never raw source); tests/test_report_latex.py checks that
# every command the captions use is listed.
LATEX_SYMBOLS = {
    "pm": "±", "mp": "∓", "times": "×", "cdot": "·", "leq": "≤", "le": "≤", "geq": "≥",
    "ge": "≥", "neq": "≠", "approx": "≈", "sim": "∼", "infty": "∞", "to": "→",
    "rightarrow": "→", "ldots": "…", "dots": "…", "alpha": "α", "beta": "β", "gamma": "γ",
    "delta": "δ", "epsilon": "ε", "varepsilon": "ε", "zeta": "ζ", "eta": "η", "theta": "θ",
    "kappa": "κ", "lambda": "λ", "mu": "μ", "nu": "ν", "xi": "ξ", "pi": "π", "rho": "ρ",
    "sigma": "σ", "tau": "τ", "phi": "φ", "varphi": "φ", "chi": "χ", "psi": "ψ", "omega": "ω",
    "Gamma": "Γ", "Delta": "Δ", "Theta": "Θ", "Lambda": "Λ", "Pi": "Π", "Sigma": "Σ",
    "Phi": "Φ", "Psi": "Ψ", "Omega": "Ω",
}
LATEX_ESCAPES = {"_": "_", "%": "%", "&": "&", "#": "#", "$": "$", "{": "{", "}": "}",
                 " ": " ", ",": " "}  # \, is a thin space
_LATEX_TOKEN = re.compile(r"\\(text|textrm|mathrm|textit|emph|mathit)\{((?:\\.|[^{}])*)\}"
                          r"|\\([A-Za-z]+)|\\(.)|\$|([A-Za-z])|(.)", re.S)


def _latex_text(text: str) -> str:
    """The argument of \text{...}: its escapes undone, HTML-escaped."""
    return html.escape(re.sub(r"\\(.)", lambda m: LATEX_ESCAPES.get(m.group(1), m.group(1)),
                              text))


def latex_to_html(text: str) -> str:
    """A caption with inline LaTeX ($...$ math, \text{...}, \alpha, \pm, \_) as safe HTML:
    math letters in italics, symbols as Unicode, every other character HTML-escaped."""
    out, in_math = [], False
    for m in _LATEX_TOKEN.finditer(text):
        wrapper, arg, command, escaped, letter, other = m.groups()
        if m.group(0) == "$":
            in_math = not in_math
        elif wrapper:
            italic = wrapper in ("textit", "emph", "mathit")
            out.append(f"<i>{_latex_text(arg)}</i>" if italic else _latex_text(arg))
        elif command:
            symbol = LATEX_SYMBOLS.get(command, command)
            greek = command in LATEX_SYMBOLS and symbol.isalpha()
            out.append(f"<i>{symbol}</i>" if in_math and greek and command.islower()
                       else html.escape(symbol))
        elif escaped:
            out.append(html.escape(LATEX_ESCAPES.get(escaped, escaped)))
        elif letter:
            out.append(f"<i>{letter}</i>" if in_math else letter)
        else:
            out.append(html.escape(other))
    return "".join(out)


def _paper_caption(captions, kind, experiment):
    by_kind = captions.get(kind) or {}
    return by_kind.get(experiment) or by_kind.get("*")


def _sources_html(path: Path) -> str:
    """The output's provenance sidecar (analysis.provenance) as one caption line."""
    from .provenance import SUFFIX, summary_line

    sidecar = Path(f"{path}{SUFFIX}")
    try:
        info = json.loads(sidecar.read_text())
    except (OSError, ValueError):
        return ""
    return f'<div class="caption">Sources: {html.escape(summary_line(info))}</div>'


def _figure_html(path: Path, report_dir: Path, title: str) -> str:
    png = path.with_suffix(".png")
    if not png.is_file():
        return f'<p class="missing">missing: {html.escape(str(png.name))} (not made yet)</p>'
    data = base64.b64encode(png.read_bytes()).decode()
    links = " ".join(f'<a href="{html.escape(os.path.relpath(path.with_suffix(ext), report_dir))}">'
                     f'{ext[1:]}</a>' for ext in (".pdf", ".csv")
                     if path.with_suffix(ext).is_file())
    return (f'<img alt="{html.escape(title)}" src="data:image/png;base64,{data}">'
            f'<div class="caption">{links}</div>' + _sources_html(path))


def _table_html(path: Path, report_dir: Path, table_id: str) -> str:
    md = path.with_suffix(".md")
    if not md.is_file():
        return f'<p class="missing">missing: {html.escape(md.name)} (not made yet)</p>'
    links = " ".join(f'<a href="{html.escape(os.path.relpath(path.with_suffix(ext), report_dir))}">'
                     f'{ext[1:]}</a>' for ext in (".csv", ".tex") if path.with_suffix(ext).is_file())
    return (markdown_to_html(md.read_text(), table_id) + f'<div class="caption">{links}</div>'
            + _sources_html(path))


def provenance(run_jsons) -> dict:
    """Counts of code commits, package versions, devices and statuses over the runs' run.json."""
    commits, versions, devices, statuses = Counter(), Counter(), Counter(), Counter()
    for path in run_jsons:
        try:
            run = json.loads(read_bytes(path).decode())
        except (OSError, ValueError):
            statuses["unreadable run.json"] += 1
            continue
        commits[str(run.get("git_commit"))[:12]] += 1
        versions[json.dumps(run.get("versions", {}), sort_keys=True)] += 1
        devices[str(run.get("device"))] += 1
        statuses[str(recorded_state(run))] += 1
    return {"runs": sum(statuses.values()), "commits": dict(commits), "devices": dict(devices),
            "statuses": dict(statuses),
            "versions": [{**json.loads(v), "runs": n} for v, n in versions.items()]}


def build_report(out_html, results_root, experiments: dict, config: dict, run_jsons,
                 captions_path=None, title="EBP reproduction suite: report") -> Path:
    """Write the page. experiments: {name: {"description", "tables": [prefix paths],
    "figures": [prefix paths], "runs_planned": int}} (prefix = path without extension), in the
    config's order; pooled figures and the config-wide tables come as experiments named
    'pooled' and 'all experiments'."""
    out_html, root = Path(out_html), Path(results_root)
    report_dir = out_html.parent
    captions = yaml.safe_load(Path(captions_path).read_text()) if captions_path else {}
    prov = provenance(run_jsons)
    parts = [f"<h1>{html.escape(title)}</h1>",
             f"<p>Results folder <code>{html.escape(str(root))}</code>: {prov['runs']} runs "
             f"found ({', '.join(f'{n} {s}' for s, n in prov['statuses'].items()) or 'none'}).</p>",
             "<nav>" + "".join(f'<a href="#{html.escape(e)}">{html.escape(e)}</a>'
                               for e in experiments) + '<a href="#provenance">provenance</a>'
             '<a href="#config">config</a></nav>']
    for name, spec in experiments.items():
        parts.append(f'<h2 id="{html.escape(name)}">{html.escape(name)}</h2>')
        if spec.get("description"):
            parts.append(f"<p>{html.escape(spec['description'])}</p>")
        for prefix in spec.get("tables", []):
            prefix = Path(prefix)
            kind = prefix.name[len(name) + 1:] if prefix.name.startswith(name + "_") \
                else prefix.name
            parts.append(f"<h3>table: {html.escape(prefix.name)}</h3>")
            parts.append(f'<p class="caption">{html.escape(KIND_CAPTIONS.get(kind, ""))}</p>')
            paper = _paper_caption(captions, kind, name)
            if paper:
                parts.append(f'<p class="paper">Paper: {latex_to_html(paper)}</p>')
            parts.append(_table_html(prefix, report_dir, prefix.name))
        for prefix in spec.get("figures", []):
            prefix = Path(prefix)
            kind = prefix.name[len(name) + 1:] if prefix.name.startswith(name + "_") \
                else prefix.name
            kind = "mechanism_figure" if kind == "mechanism" else kind
            parts.append(f"<figure><h3>figure: {html.escape(prefix.name)}</h3>")
            parts.append(_figure_html(prefix, report_dir, prefix.name))
            parts.append(f'<figcaption class="caption">{html.escape(KIND_CAPTIONS.get(kind, ""))}'
                         "</figcaption>")
            paper = _paper_caption(captions, kind, name)
            if paper:
                parts.append(f'<p class="paper">Paper: {latex_to_html(paper)}</p>')
            parts.append("</figure>")
    parts.append('<h2 id="provenance">provenance</h2>')
    parts.append("<p>Code commits (runs): " + ", ".join(
        f"<code>{html.escape(c)}</code> ({n})" for c, n in prov["commits"].items()) + "; devices: "
        + ", ".join(f"{html.escape(d)} ({n})" for d, n in prov["devices"].items()) + ".</p>")
    parts.append("<pre>" + html.escape(yaml.safe_dump(prov["versions"], sort_keys=False))
                 + "</pre>")
    parts.append('<h2 id="config">config</h2><pre>'
                 + html.escape(yaml.safe_dump(config, sort_keys=False, allow_unicode=True))
                 + "</pre>")
    parts.append('<pre id="selftest">not run</pre>')
    page = ("<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>"
            + html.escape(title) + f"</title><style>{STYLE}</style>{SELFTEST}</head><body>"
            + "\n".join(parts) + "</body></html>\n")
    return write_text(out_html, page)


# ------------------------------------------------------------------------------ browser check
def chromium_binary():
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def check_in_browser(page, screenshot=None, timeout=120) -> list[str]:
    """Open the page in headless Chromium as a reader would; returns the problems found (empty:
    none): an image that does not decode, a table without rows, a script error or console
    error, a relative link whose file does not exist. Saves a screenshot when asked."""
    import re
    import subprocess

    page = Path(page).resolve()
    browser = chromium_binary()
    if browser is None:
        return ["no Chromium found (apt-get install chromium)"]
    base = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
            "--v=0", f"--user-data-dir={page.parent / '.chromium-profile'}"]
    done = subprocess.run(base + ["--virtual-time-budget=10000", "--dump-dom", page.as_uri()],
                          capture_output=True, text=True, timeout=timeout)
    problems = []
    match = re.search(r'<pre id="selftest">(.*?)</pre>', done.stdout, re.S)
    if not match or match.group(1).strip() == "not run":
        problems.append("the page's self-test did not run (no load event?)")
    else:
        result = json.loads(html.unescape(match.group(1)))
        problems += [f"image does not decode: {alt}" for alt in result["broken_images"]]
        problems += [f"table without rows: {tid}" for tid in result["empty_tables"]]
        problems += [f"script error: {err}" for err in result["errors"]]
        if result["images"] == 0:
            problems.append("no images on the page")
    for line in done.stderr.splitlines():
        if "CONSOLE" in line and ("Uncaught" in line or "rror" in line):
            problems.append(f"console: {line.strip()}")
    for href in re.findall(r'href="([^"#][^"]*)"', done.stdout):
        if "://" in href or href.startswith("data:"):
            continue
        if not (page.parent / html.unescape(href)).exists():
            problems.append(f"broken link: {href}")
    if screenshot:
        subprocess.run(base + ["--virtual-time-budget=10000", f"--screenshot={screenshot}",
                               "--window-size=1280,2400", page.as_uri()],
                       capture_output=True, timeout=timeout)
        if not Path(screenshot).is_file():
            problems.append("no screenshot written")
    import shutil
    shutil.rmtree(page.parent / ".chromium-profile", ignore_errors=True)
    return problems


if __name__ == "__main__":
    import sys

    if len(sys.argv) not in (3, 4) or sys.argv[1] != "check":
        sys.exit("usage: python -m analysis.report check PAGE [SCREENSHOT.png]")
    found = check_in_browser(sys.argv[2], sys.argv[3] if len(sys.argv) == 4 else None)
    for problem in found:
        print(f"report check: {problem}")
    print(f"report check: {len(found)} problem(s) in {sys.argv[2]}")
    sys.exit(1 if found else 0)
