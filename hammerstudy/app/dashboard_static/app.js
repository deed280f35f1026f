// hammerstudy dashboard: plain DOM and Plotly.js over the JSON of app/dashboard.py.
// Pages (the hash): #/ the stores, #/study?store=S, #/run?store=S&run=R,
// #/diff?a_store=S&a=R&b_store=S&b=R. Polling stops while the tab is hidden.
"use strict";

const POLL_MS = 10000;       // the store list, a study's progress and its rows
const ANALYSIS_MS = 20000;   // a study's analysis (the server throttles it further)
let timers = [];
let pickedForDiff = null;    // {store, run} chosen as A for a comparison

// Plotly.js (4.8 MB, seconds to compile on a busy machine) is loaded when the first plot
// is drawn, not with the page: the tables show at once, and the plots follow.
let plotly = null;
function loadPlotly() {
  if (!plotly) plotly = new Promise(resolve => {
    const script = document.createElement("script");
    script.src = "/static/plotly.min.js";
    script.addEventListener("load", () => resolve(window.Plotly));
    script.addEventListener("error", () => resolve(null));
    document.head.append(script);
  });
  return plotly;
}
function plot(div, traces, layout) {
  loadPlotly().then(P => {
    if (!P) { fill(div, el("p", {class: "problem", text: "Plotly.js did not load: no plot"})); return; }
    P.react(div, traces, layout);
  });
}

function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "text") node.textContent = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

// replaceChildren with what el() accepts: nested lists, and null for "nothing"
function fill(node, ...children) {
  node.replaceChildren(...children.flat(Infinity).filter(c => c !== null && c !== undefined && c !== false));
}

function num(x, digits = 4) {
  if (x === null || x === undefined) return "—";
  if (typeof x !== "number") return String(x);
  if (Number.isInteger(x) && Math.abs(x) < 1e12) return String(x);
  const a = Math.abs(x);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}
function pct(p) { return p === null || p === undefined ? "—" : (100 * p).toFixed(1) + " %"; }
function duration(s) {
  if (s === null || s === undefined) return "—";
  s = Math.round(s);
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return h ? `${h} h ${m} min` : m ? `${m} min ${r} s` : `${r} s`;
}
function when(iso) { return iso ? iso.replace("T", " ").replace(/\.\d+/, "").replace("+00:00", " UTC") : "—"; }
function link(route, params) { return "#/" + route + "?" + new URLSearchParams(params).toString(); }

async function api(path, params) {
  const url = "/api/" + path + (params ? "?" + new URLSearchParams(params).toString() : "");
  const response = await fetch(url, {cache: "no-store"});
  const body = await response.json();
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

let generation = 0;          // one per page shown: a late answer of a page left does nothing
function every(ms, fn) {
  const mine = generation;
  if (mine !== generation) return;
  const tick = () => { if (!document.hidden && mine === generation) fn().catch(showError); };
  tick();
  timers.push(setInterval(tick, ms));
}
function showError(error) {
  const page = document.getElementById("page");
  let box = document.getElementById("error-line");
  if (!box) { box = el("p", {id: "error-line", class: "problem"}); page.prepend(box); }
  box.textContent = "the server did not answer: " + error.message;
}
function clearError() { const b = document.getElementById("error-line"); if (b) b.remove(); }

// What each part of the page last showed: an answer equal to it draws nothing (a page
// left open on a study redraws only what changed, and takes little from its workers).
let shown = {};
function unchanged(id, data) {
  const text = JSON.stringify(data);
  if (shown[id] === text && document.getElementById(id)) return true;
  shown[id] = text;
  return false;
}

function replace(id, node) {
  const old = document.getElementById(id);
  node.id = id;
  if (old) old.replaceWith(node);
  return node;
}

function progressBar(stored, planned) {
  const share = planned ? Math.min(1, stored / planned) : 0;
  return el("span", {class: "bar", title: planned ? pct(share) : "planned rows unknown"},
            el("span", {style: `width:${(100 * share).toFixed(1)}%`}));
}
function badge(state) { return el("span", {class: "badge " + state, "data-state": state}, state); }
function rowsText(s) { return s.planned ? `${s.stored} of ${s.planned}` : `${s.stored}`; }

// ------------------------------------------------------------------ the stores

function storesPage(page) {
  fill(page, el("h1", {text: "Run stores"}), el("div", {id: "stores"}));
  every(POLL_MS, async () => {
    const data = await api("stores");
    clearError();
    if (unchanged("stores", data)) return;
    document.getElementById("clock").textContent = "under " + data.root;
    const head = el("tr", {}, ["kind", "study / path", "rows", "", "failed", "state",
      "rate", "ETA", "started", "git"].map(h => el("th", {text: h})));
    const rows = data.stores.map(s => el("tr", {class: "click", "data-store": s.path,
        onclick: () => { location.hash = link("study", {store: s.path}); }},
      el("td", {text: s.kind}),
      el("td", {}, el("a", {href: link("study", {store: s.path})}, s.path),
         s.description ? el("div", {class: "muted", text: s.description}) : null,
         s.problems.length ? el("div", {class: "problem",
           text: `${s.problems.length} file(s) unreadable`}) : null),
      el("td", {class: "num", text: rowsText(s)}),
      el("td", {}, progressBar(s.stored, s.planned)),
      el("td", {class: "num", text: s.failed}),
      el("td", {}, badge(s.state)),
      el("td", {class: "num", text: s.state === "running" && s.rate_per_s ?
        num(60 * s.rate_per_s, 3) + " /min" : "—"}),
      el("td", {text: s.state === "running" ? duration(s.eta_s) : "—"}),
      el("td", {text: when(s.started)}),
      el("td", {class: "mono", text: (s.git_revision || "").slice(0, 7)})));
    replace("stores", data.stores.length ? el("table", {}, head, rows) :
      el("p", {class: "muted", text: "no run stores here yet"}));
  });
}

// ------------------------------------------------------------------ a study

function shareTable(title, shares) {
  if (!shares || !shares.length) return null;
  return el("table", {class: "shares"},
    el("tr", {}, [title, "rows", "share", "95 % interval"].map(h => el("th", {text: h}))),
    shares.map(s => el("tr", {"data-label": s.label},
      el("td", {}, el("span", {class: "swatch", style: `background:${s.colour}`}), s.name),
      el("td", {class: "num", text: s.rows}),
      el("td", {class: "num", text: pct(s.p)}),
      el("td", {class: "num", text: `${pct(s.low)} – ${pct(s.high)}`}))));
}

function renderOverview(o) {
  const cards = el("div", {class: "cards"},
    el("div", {class: "card"}, el("div", {class: "k", text: "rows stored"}),
       el("div", {class: "v", id: "rows-count", "data-stored": o.stored, text: rowsText(o)}),
       progressBar(o.stored, o.planned)),
    el("div", {class: "card"}, el("div", {class: "k", text: "state"}), badge(o.state)),
    el("div", {class: "card"}, el("div", {class: "k", text: "status"}),
       el("div", {id: "statuses"}, Object.entries(o.statuses).map(([k, v]) =>
         el("div", {"data-status": k}, `${k}: `, el("b", {text: v}))))),
    el("div", {class: "card"}, el("div", {class: "k", text: "rate"}),
       el("div", {class: "v", text: o.rate_per_s ? num(60 * o.rate_per_s, 3) + " rows/min" : "—"})),
    el("div", {class: "card"}, el("div", {class: "k", text: "ETA"}),
       el("div", {class: "v", id: "eta", "data-eta": o.eta_s === null ? "" : o.eta_s,
                  text: o.state === "running" ? duration(o.eta_s) : "—"})),
    el("div", {class: "card"}, el("div", {class: "k", text: "started"}),
       el("div", {text: when(o.started)}), el("div", {class: "k", text: "last row " + when(o.last_row)})));
  const border = o.borderline ? el("p", {id: "borderline", "data-rows": o.borderline.rows},
    `${o.borderline.rows} of ${o.borderline.of} rows have a borderline orbit verdict ` +
    "(marked ◆ on the map and in the table)") : null;
  return el("div", {},
    el("h1", {}, `${o.kind} `, el("span", {class: "mono", text: o.study_ids.join(", ") || o.path})),
    o.description ? el("p", {class: "muted", text: o.description}) : null,
    o.note ? el("p", {class: "note", text: o.note}) : null,
    el("div", {id: "problems"}, o.problems.map(p => el("p", {class: "problem", text: "unreadable: " + p}))),
    cards,
    el("div", {class: "grid2"}, shareTable("regime", o.regimes), shareTable("orbit", o.orbits)),
    border,
    el("p", {class: "muted"}, `store ${o.path}, ${o.files} row files; hammerstudy ${o.version || "?"}, ` +
       `git ${(o.git_revision || "unknown").slice(0, 10)}`));
}

function sobolPanel(p, box) {
  if (p.wait) return el("p", {class: "muted", text: p.wait});
  const select = el("select", {id: "sobol-metric"}, p.metrics.map(m => el("option", {value: m.metric}, m.label)));
  const previous = box.dataset.metric;
  if (previous && p.metrics.some(m => m.metric === previous)) select.value = previous;
  const chart = el("div", {class: "plot", id: "sobol-chart"});
  const verdicts = el("table", {id: "sobol-verdicts"},
    el("tr", {}, ["metric", "N", "verdict", "largest CI half-width"].map(h => el("th", {text: h}))),
    p.metrics.map(m => el("tr", {"data-metric": m.metric},
      el("td", {text: m.label}), el("td", {class: "num", text: m.n_base}),
      el("td", {class: "verdict " + (m.converged ? "ok" : "no"),
                text: m.converged ? "converged" : (m.suggested_n ?
                  `not converged: raise study.n to about ${m.suggested_n}` : "not converged")}),
      el("td", {class: "num", text: num(m.max_half_width, 3)}))));
  const table = el("table", {id: "sobol-table"},
    el("tr", {}, ["metric", "factor", "S1", "±", "ST", "±", "flags"].map(h => el("th", {text: h}))),
    p.table.map(r => el("tr", {"data-metric": r.metric, "data-factor": r.factor,
        "data-s1": r.S1, "data-s1-conf": r.S1_conf, "data-st": r.ST, "data-st-conf": r.ST_conf},
      el("td", {text: r.metric}), el("td", {text: r.factor_label || r.factor}),
      el("td", {class: "num", text: num(r.S1, 3)}), el("td", {class: "num", text: num(r.S1_conf, 2)}),
      el("td", {class: "num", text: num(r.ST, 3)}), el("td", {class: "num", text: num(r.ST_conf, 2)}),
      el("td", {class: "muted small", text: (r.flags || "").replaceAll("_", " ").replaceAll(";", "; ")}))));
  const draw = () => {
    box.dataset.metric = select.value;
    for (const tr of table.querySelectorAll("tr[data-metric]")) tr.hidden = tr.dataset.metric !== select.value;
    const rows = p.table.filter(r => r.metric === select.value);
    const names = rows.map(r => r.factor_label || r.factor);
    const clip = v => v === null ? null : Math.max(0, Math.min(1, v));
    plot(chart, [
      {type: "bar", name: "S1", x: names, y: rows.map(r => clip(r.S1)),
       error_y: {type: "data", array: rows.map(r => r.S1_conf)}},
      {type: "bar", name: "ST", x: names, y: rows.map(r => clip(r.ST)),
       error_y: {type: "data", array: rows.map(r => r.ST_conf)}}],
      {barmode: "group", margin: {t: 30, b: 120}, yaxis: {title: {text: "index (clipped to [0, 1])"}, range: [0, 1.1]},
       title: {text: "Sobol' indices with 95 % bootstrap CIs", font: {size: 13}}});
  };
  select.addEventListener("change", draw);
  setTimeout(draw, 0);
  return el("div", {},
    el("p", {}, `${p.blocks} of ${p.planned_blocks} Saltelli blocks complete; the indices are recomputed ` +
      "as blocks complete (the report adds the convergence curve).", p.skipped.map(s => el("div", {class: "note", text: s}))),
    verdicts, el("div", {class: "controls"}, "metric ", select), chart, table);
}

function morrisPanel(p) {
  if (p.wait) return el("p", {class: "muted", text: p.wait});
  return el("div", {}, el("p", {text: `${p.trajectories} of ${p.planned_trajectories} trajectories complete`}),
    el("table", {id: "morris-table"},
      el("tr", {}, ["metric", "factor", "μ*", "± CI", "σ", "μ"].map(h => el("th", {text: h}))),
      p.table.map(r => el("tr", {}, el("td", {text: r.metric}), el("td", {text: r.factor_label}),
        el("td", {class: "num", text: num(r.mu_star)}), el("td", {class: "num", text: num(r.mu_star_conf, 2)}),
        el("td", {class: "num", text: num(r.sigma)}), el("td", {class: "num", text: num(r.mu)})))));
}

function paretoPanel(p) {
  if (p.wait) return el("p", {class: "muted", text: p.wait});
  const [ox, oy] = p.objectives;
  const chart = el("div", {class: "plot", id: "pareto-chart"});
  if (oy) setTimeout(() => plot(chart, [
    {type: "scattergl", mode: "markers", name: "trials", x: p.trials.map(t => t[ox.metric]),
     y: p.trials.map(t => t[oy.metric]), marker: {color: "#98a2b3", size: 6}},
    {type: "scatter", mode: "markers+lines", name: "Pareto front", x: p.front.map(t => t[ox.metric]),
     y: p.front.map(t => t[oy.metric]), line: {shape: "hv"},
     marker: {color: p.front.map(t => p.within_noise[t.sample_index] !== undefined ? "#b54708" : "#b42318"), size: 10},
     text: p.front.map(t => p.within_noise[t.sample_index] !== undefined ?
       `trial ${t.sample_index}: may be dominated within the noise by ${p.within_noise[t.sample_index]}` : `trial ${t.sample_index}`)}],
    {margin: {t: 30}, xaxis: {title: {text: `${ox.label} (${ox.direction})`}},
     yaxis: {title: {text: `${oy.label} (${oy.direction})`}}}), 0);
  return el("div", {}, el("p", {text: `${p.front.length} designs on the front of ${p.trials.length} trials that ran ` +
    "(orange: another front design may dominate it within the noise)"}), chart);
}

function exceedancePanel(p) {
  return el("table", {id: "exceedance-table"},
    el("tr", {}, [p.by_variant ? "variant" : null, "event", "rows", "probability", `${Math.round(100 * p.conf_level)} % interval`,
      "bounds over all rows", "undecided"].filter(h => h).map(h => el("th", {text: h}))),
    p.events.map(e => el("tr", {"data-variant": e.variant || "", "data-threshold": e.threshold,
        "data-exceeding": e.exceeding,
        "data-p": e.p, "data-low": e.low, "data-high": e.high},
      p.by_variant ? el("td", {text: e.variant}) : null,
      el("td", {text: e.event}), el("td", {class: "num", text: `${e.exceeding} of ${e.ran}`}),
      el("td", {class: "num", text: pct(e.p)}), el("td", {class: "num", text: `${pct(e.low)} – ${pct(e.high)}`}),
      el("td", {class: "num", text: `${pct(e.bound_low)} – ${pct(e.bound_high)}`}),
      el("td", {class: "num", text: e.undecided}))));
}

function comparisonPanel(p) {
  const ci = d => d.estimate === null ? "—" : `${num(d.estimate, 3)} [${num(d.low, 3)}, ${num(d.high, 3)}]`;
  const level = `${Math.round(100 * p.conf_level)} %`;
  return el("div", {},
    el("p", {class: "muted", text: "Every sample runs under every variant: the paired difference (the same samples) " +
      "beside the interval two separate studies of the same size would give."}),
    el("table", {id: "comparison-table"},
      el("tr", {}, ["difference", "metric", "pairs", `paired [${level}]`, `two separate studies [${level}]`,
        "share of samples lower"].map(h => el("th", {text: h}))),
      p.differences.map(d => el("tr", {"data-metric": d.metric, "data-reference": d.reference, "data-other": d.other,
          "data-paired": d.paired.estimate, "data-paired-low": d.paired.low, "data-paired-high": d.paired.high,
          "data-unpaired-low": d.unpaired.low, "data-unpaired-high": d.unpaired.high},
        el("td", {text: `${d.other} − ${d.reference}`}), el("td", {text: d.label}),
        el("td", {class: "num", text: d.pairs}), el("td", {class: "num", text: ci(d.paired)}),
        el("td", {class: "num", text: ci(d.unpaired)}),
        el("td", {class: "num", text: `${pct(d.share_less.p)} (${pct(d.share_less.low)} – ${pct(d.share_less.high)})`})))),
    el("table", {id: "comparison-events"},
      el("tr", {}, ["difference", "event", "pairs", `paired [${level}]`, `two separate studies [${level}]`]
        .map(h => el("th", {text: h}))),
      p.events.map(e => el("tr", {},
        el("td", {text: `${e.other} − ${e.reference}`}), el("td", {text: e.event}),
        el("td", {class: "num", text: e.pairs}), el("td", {class: "num", text: ci(e.paired)}),
        el("td", {class: "num", text: ci(e.unpaired)})))));
}

function regimeMapPanel(p) {
  const chart = el("div", {class: "plot", id: "regime-map"});
  const pts = p.points, traces = [];
  for (const regime of [...new Set(pts.regime)]) {
    const idx = pts.regime.map((r, i) => r === regime ? i : -1).filter(i => i >= 0);
    traces.push({type: "scattergl", mode: "markers", name: regime, x: idx.map(i => pts.x[i]),
      y: idx.map(i => pts.y[i]), text: idx.map(i => pts.run_id[i]),
      marker: {size: 7, color: p.regime_colours[regime] || "#595959"}});
  }
  for (const [orbit, colour] of Object.entries(p.orbit_colours)) {
    const idx = pts.orbit.map((o, i) => o === orbit ? i : -1).filter(i => i >= 0);
    if (idx.length) traces.push({type: "scattergl", mode: "markers", name: orbit.replace("_", " "),
      x: idx.map(i => pts.x[i]), y: idx.map(i => pts.y[i]),
      marker: {size: 12, color: "rgba(0,0,0,0)", line: {color: colour, width: 1.5}}});
  }
  if (pts.borderline) {
    const idx = pts.borderline.map((b, i) => b ? i : -1).filter(i => i >= 0);
    if (idx.length) traces.push({type: "scattergl", mode: "markers", name: "borderline orbit",
      x: idx.map(i => pts.x[i]), y: idx.map(i => pts.y[i]),
      marker: {size: 13, symbol: "diamond-open", color: "#101828"}});
  }
  setTimeout(() => plot(chart, traces, {margin: {t: 20},
    xaxis: {title: {text: p.x.label}}, yaxis: {title: {text: p.y.label}}},
    ), 0);
  return el("div", {}, el("p", {class: "muted", text: `${p.shown} of ${p.of} rows; the axes are the two factors ` +
    "whose values differ most between the working runs and the others (KS distance); rings: motions without a period"}), chart);
}

const PANELS = {sobol: ["Sobol' indices", sobolPanel], morris: ["Morris screening", morrisPanel],
  pareto: ["Pareto front", paretoPanel], exceedance: ["Probability of exceeding the EU exposure values", exceedancePanel],
  comparison: ["Paired differences of the variants", comparisonPanel],
  regime_map: ["Regime map", regimeMapPanel]};

function renderAnalysis(a) {
  const parts = [el("p", {class: "muted", text: `analysis of ${a.rows} rows at ${a.computed_at} ` +
    `(took ${num(a.cost_s, 2)} s; recomputed as rows arrive, at most 0.5 % of the time)`})];
  for (const p of a.panels) {
    const [title, render] = PANELS[p.kind] || [p.kind, () => el("pre", {text: JSON.stringify(p, null, 1)})];
    parts.push(el("h2", {text: title}));
    const inner = el("div", {id: "panel-" + p.kind});
    if (p.kind === "sobol") { const old = document.getElementById("panel-sobol"); if (old) inner.dataset.metric = old.dataset.metric || ""; }
    inner.append(p.error ? el("p", {class: "problem", text: p.error}) : render(p, inner));
    parts.push(inner);
  }
  return el("div", {}, parts);
}

function rowsTable(store, state, data, reload) {
  const filters = el("div", {class: "controls"}, "filter:",
    ["status", "regime", "orbit"].map(key => {
      const input = el("input", {placeholder: key, size: 10, value: state.filters[key] || "", "data-filter": key});
      input.addEventListener("change", () => { state.filters[key] = input.value.trim(); state.page = 0; reload(); });
      return input;
    }),
    el("span", {class: "muted", id: "rows-total", text: `${data.total} of ${data.of} rows`}),
    el("button", {disabled: data.page <= 0, onclick: () => { state.page--; reload(); }}, "◀"),
    `page ${data.page + 1} of ${data.pages}`,
    el("button", {disabled: data.page >= data.pages - 1, onclick: () => { state.page++; reload(); }}, "▶"),
    pickedForDiff ? el("span", {class: "note", text: `A = ${pickedForDiff.run.slice(0, 10)}: click "B" on another row`}) : null);
  const head = el("tr", {}, el("th", {text: "compare"}), data.columns.map(c => el("th", {
    class: "sortable", title: "sort by " + c.label,
    onclick: () => { state.desc = state.sort === c.column ? !state.desc : false; state.sort = c.column; reload(); }},
    c.label + (data.sort === c.column ? (data.descending ? " ▼" : " ▲") : ""))));
  const body = data.rows.map(r => {
    const pick = el("button", {title: "compare", onclick: ev => {
      ev.stopPropagation();
      if (!pickedForDiff) { pickedForDiff = {store, run: r.run_id}; reload(); }
      else { const a = pickedForDiff; pickedForDiff = null;
             location.hash = link("diff", {a_store: a.store, a: a.run, b_store: store, b: r.run_id}); }
    }}, pickedForDiff ? "B" : "A");
    return el("tr", {class: "click", "data-run": r.run_id,
        onclick: () => { location.hash = link("run", {store, run: r.run_id}); }},
      el("td", {}, pick),
      data.columns.map(c => {
        let v = r[c.column];
        if (c.column === "orbit_borderline") v = v ? "◆ borderline" : "";
        if (c.column === "run_id" && v) v = v.slice(0, 12);
        if (c.column === "error" && v) v = v.slice(0, 60);
        return el("td", {class: typeof v === "number" ? "num" : "", text: typeof v === "number" ? num(v) : (v ?? "—")});
      }));
  });
  return el("div", {}, filters, el("table", {id: "rows-table"}, head, body));
}

function studyPage(page, params) {
  const store = params.get("store");
  const state = {sort: "sample_index", desc: false, filters: {}, page: 0};
  fill(page, el("p", {}, el("a", {href: "#/"}, "← stores")), el("div", {id: "overview"}),
    el("div", {id: "analysis"}), el("h2", {text: "Rows"}), el("div", {id: "rows"}));
  const loadRows = async () => {
    const q = {store, sort: state.sort, desc: state.desc ? "1" : "0", page: state.page};
    for (const [k, v] of Object.entries(state.filters)) if (v) q[k] = v;
    const data = await api("rows", q);
    if (unchanged("rows", [data, pickedForDiff])) return;
    replace("rows", rowsTable(store, state, data, () => loadRows().catch(showError)));
  };
  let analysing = false;  // the analysis is asked for once the page shows the rows
  const mine = generation;
  every(POLL_MS, async () => {
    const [overview] = await Promise.all([api("overview", {store}), loadRows()]);
    document.getElementById("clock").textContent = "updated " + new Date().toLocaleTimeString();
    if (!unchanged("overview", overview)) replace("overview", renderOverview(overview));
    clearError();
    if (!analysing && mine === generation) {
      analysing = true;
      every(ANALYSIS_MS, async () => {
        const analysis = await api("analysis", {store});
        if (!unchanged("analysis", analysis)) replace("analysis", renderAnalysis(analysis));
      });
    }
  });
}

// ------------------------------------------------------------------ a run

function kv(rows) {
  return el("table", {}, rows.filter(r => r[1] !== null && r[1] !== undefined).map(
    ([k, v]) => el("tr", {}, el("th", {text: k}), el("td", {}, v))));
}

async function runPage(page, params) {
  const store = params.get("store"), id = params.get("run");
  const r = await api("run", {store, run: id});
  const labels = r.labels;
  const metrics = el("table", {id: "run-metrics"},
    el("tr", {}, ["metric", "value", "± 95 %", "unit", "column"].map(h => el("th", {text: h}))),
    r.metrics.map(m => el("tr", {"data-metric": m.metric, "data-value": m.value, title: m.description},
      el("td", {text: m.label}), el("td", {class: "num value", text: m.text}),
      el("td", {class: "num", text: m.ci95_text ?? ""}), el("td", {text: m.unit}),
      el("td", {class: "mono muted", text: m.metric}))));
  const config = el("table", {id: "run-config"}, r.config.map(section => [
    el("tr", {}, el("th", {colspan: 3, text: section.group})),
    section.rows.map(([k, v, u]) => el("tr", {}, el("td", {class: "mono", text: k}),
      el("td", {class: "num", text: v}), el("td", {class: "muted", text: u})))]));
  const series = el("div", {id: "series"}, el("p", {class: "muted",
    text: "simulating the steady state again from the stored configuration (the store keeps metrics, not series)…"}));
  fill(page, 
    el("p", {}, el("a", {href: link("study", {store})}, "← " + store)),
    el("h1", {}, "run ", el("span", {class: "mono", text: r.run_id})),
    kv([["study", `${r.study_id}, sample ${r.sample_index}`], ["status", r.status],
        ["finished", when(r.finished_at)], ["wall time", r.wall_time_s === null ? null : num(r.wall_time_s) + " s"],
        ["error", r.error], ["error kind", r.error_kind]]),
    el("h2", {text: "Labels and their evidence"}),
    kv([["regime", labels.regime ? `${labels.regime_name} (${labels.regime}): ${labels.regime_meaning}` : null],
        ["orbit", labels.orbit ? `${labels.orbit_name} (${labels.orbit}): ${labels.orbit_meaning}` : null],
        ["borderline", labels.borderline === undefined ? null : (labels.borderline ? "◆ yes" : "no")],
        ["orbit evidence", labels.orbit_evidence ?? null]]),
    el("table", {id: "run-evidence"}, labels.evidence.map(e => el("tr", {title: e.description},
      el("td", {text: e.label}), el("td", {class: "num", text: e.text}), el("td", {class: "muted", text: e.unit})))),
    el("h2", {text: "Steady-state series"}), series,
    el("h2", {text: "Metrics"}), metrics,
    el("h2", {text: "Configuration"}), config,
    r.stats.length ? [el("h2", {text: "Solver statistics"}), kv(r.stats.map(s => [s.name, s.text]))] : null,
    el("h2", {text: "Provenance"}), kv(Object.entries(r.provenance)),
    el("h2", {text: "Open it again"}),
    el("pre", {id: "commands", text: [r.commands.show, r.commands.rerun].filter(Boolean).join("\n")}));
  const s = await api("series", {store, run: id});
  if (s.error) { fill(series, el("p", {class: "problem", text: s.error})); return; }
  const check = s.check;
  const agree = check.again !== null && check.stored !== null &&
    Math.abs(check.again - check.stored) <= 1e-9 * Math.max(1, Math.abs(check.stored));
  fill(series, el("p", {class: agree ? "muted" : "note",
    text: `simulated again: ${check.label} = ${num(check.again, 6)} (stored ${num(check.stored, 6)})` +
      (agree ? ", the stored run" : ": differs from the stored row (another package version?)")}),
    el("div", {class: "grid2"}, s.traces.map(tr => {
      const div = el("div", {class: "plot"});
      setTimeout(() => plot(div, [{type: "scattergl", mode: "lines", x: s.t_s, y: tr.y, name: tr.label}],
        {margin: {t: 30}, title: {text: tr.label, font: {size: 13}}, xaxis: {title: {text: "time in the period [s]"}},
         yaxis: {title: {text: `${tr.label} [${tr.unit}]`}}}), 0);
      return div;
    })));
}

async function diffPage(page, params) {
  const d = await api("diff", Object.fromEntries(params));
  fill(page, 
    el("h1", {text: "Two runs side by side"}),
    el("table", {}, el("tr", {}, el("th"), el("th", {text: "A"}), el("th", {text: "B"})),
      el("tr", {}, el("th", {text: "run"}),
        el("td", {}, el("a", {href: link("run", {store: d.a.store, run: d.a.run_id}), class: "mono"}, d.a.run_id)),
        el("td", {}, el("a", {href: link("run", {store: d.b.store, run: d.b.run_id}), class: "mono"}, d.b.run_id))),
      el("tr", {}, el("th", {text: "store"}), el("td", {text: `${d.a.store} #${d.a.sample_index}`}),
        el("td", {text: `${d.b.store} #${d.b.sample_index}`})),
      d.head.map(h => el("tr", {}, el("th", {text: h.name}), el("td", {text: h.a}), el("td", {text: h.b})))),
    d.same_run ? el("p", {class: "note", text: "the same run id: the same configuration and package version"}) : null,
    el("h2", {text: `Configuration: ${d.config.length} value${d.config.length === 1 ? " differs" : "s differ"}`}),
    el("table", {id: "diff-config"}, el("tr", {}, ["key", "A", "B", "unit"].map(h => el("th", {text: h}))),
      d.config.map(c => el("tr", {"data-key": c.key}, el("td", {class: "mono", text: c.key}),
        el("td", {class: "num", text: c.a}), el("td", {class: "num", text: c.b}), el("td", {class: "muted", text: c.unit})))),
    el("h2", {text: "Metrics: B against A, largest change first"}),
    el("table", {id: "diff-metrics"}, el("tr", {}, ["metric", "A", "B", "change", "unit"].map(h => el("th", {text: h}))),
      d.metrics.map(m => el("tr", {"data-metric": m.metric}, el("td", {text: m.label}),
        el("td", {class: "num", text: m.a}), el("td", {class: "num", text: m.b}),
        el("td", {class: "num", text: m.change}), el("td", {class: "muted", text: m.unit})))));
}

// ------------------------------------------------------------------ routing

async function route() {
  timers.forEach(clearInterval);
  timers = [];
  generation++;
  shown = {};
  const page = document.getElementById("page");
  const hash = location.hash.replace(/^#\/?/, "");
  const [name, query] = hash.split("?");
  const params = new URLSearchParams(query || "");
  try {
    if (name === "study") studyPage(page, params);
    else if (name === "run") await runPage(page, params);
    else if (name === "diff") await diffPage(page, params);
    else storesPage(page);
  } catch (error) {
    fill(page, el("p", {class: "problem", text: error.message === "not found" ?
      "not found: no such store or run under this dashboard's directory" : error.message}),
      el("p", {}, el("a", {href: "#/"}, "← stores")));
  }
}
window.addEventListener("hashchange", route);
document.addEventListener("visibilitychange", () => { if (!document.hidden) route(); });
window.addEventListener("DOMContentLoaded", route);
