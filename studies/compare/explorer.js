(function () {
  "use strict";
  var $ = function (id) { return document.getElementById(id); };
  var D = JSON.parse($("explorer-data").textContent);
  var cols = D.columns.map(function (c) {
    var values = c.kind === "text" ? c.codes.map(function (k) { return c.dict[k]; }) : c.values;
    return { name: c.name, kind: c.kind, values: values };
  });
  var N = D.n, PAGE = D.page;
  var state = { filters: {}, sort: -1, desc: false, group: -1, page: 0 };
  var view = [], groups = null, series = null;

  function g3(v) {
    if (v === null || v === undefined) return "-";
    if (typeof v !== "number") return String(v);
    if (v === 0) return "0";
    if (!isFinite(v)) return v > 0 ? "inf" : "-inf";
    var e = Math.floor(Math.log10(Math.abs(Number(v.toPrecision(3)))));
    if (e < -4 || e >= 3) {
      var p = v.toExponential(2).split("e");
      var mant = p[0].indexOf(".") >= 0 ? p[0].replace(/\.?0+$/, "") : p[0];
      var ex = p[1].replace(/^([+-])(\d)$/, function (_, s, d) { return s + "0" + d; });
      return mant + "e" + ex;
    }
    var s = v.toPrecision(3);
    return s.indexOf(".") >= 0 ? s.replace(/\.?0+$/, "") : s;
  }
  function cell(c, i) {
    var v = cols[c].values[i];
    if (cols[c].kind === "text") return v;
    return cols[c].kind === "int" && v !== null ? String(v) : g3(v);
  }
  function missing(v) { return v === null || v === undefined || v === ""; }
  function esc(s) {
    return String(s).replace(/[&<>"]/g, function (ch) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[ch];
    });
  }

  var NUM = "[-+]?(?:\\d+\\.?\\d*|\\.\\d+)(?:e[-+]?\\d+)?";
  var CMP = new RegExp("^(<=|>=|!=|<|>|=)?\\s*(" + NUM + ")$", "i");
  var RANGE = new RegExp("^(" + NUM + ")\\s*\\.\\.\\s*(" + NUM + ")$", "i");
  function numeric(c, q) {
    var vals = cols[c].values, m = q.match(RANGE);
    if (m) {
      var a = +m[1], b = +m[2];
      return function (i) { var v = vals[i]; return v !== null && v >= a && v <= b; };
    }
    m = q.match(CMP);
    if (!m) return null;
    var x = +m[2], shown = g3(x), op = m[1] || "=";
    return function (i) {
      var v = vals[i];
      if (v === null) return false;
      if (op === "<") return v < x;
      if (op === "<=") return v <= x;
      if (op === ">") return v > x;
      if (op === ">=") return v >= x;
      if (op === "!=") return g3(v) !== shown;
      return g3(v) === shown;
    };
  }
  function one(c, q) {
    if (q === "-") return function (i) { return missing(cols[c].values[i]); };
    if (cols[c].kind !== "text") { var f = numeric(c, q); if (f) return f; }
    var exact = q.charAt(0) === "=", want = (exact ? q.slice(1) : q).toLowerCase();
    return function (i) {
      var s = cell(c, i).toLowerCase();
      return exact ? s === want : s.indexOf(want) >= 0;
    };
  }
  function predicate(c, raw) {
    if (raw.trim().charAt(0) === "=") return one(c, raw.trim());  // exact: the whole text, commas and all
    var alts = raw.split(",").map(function (s) { return s.trim(); }).filter(function (s) { return s; });
    if (!alts.length) return null;
    var fs = alts.map(function (q) { return one(c, q); });
    return function (i) { for (var k = 0; k < fs.length; k++) if (fs[k](i)) return true; return false; };
  }

  function applyView() {
    var preds = [];
    Object.keys(state.filters).forEach(function (c) {
      var p = predicate(+c, state.filters[c]);
      if (p) preds.push(p);
    });
    var out = [];
    for (var i = 0; i < N; i++) {
      var ok = true;
      for (var k = 0; k < preds.length && ok; k++) ok = preds[k](i);
      if (ok) out.push(i);
    }
    if (state.sort >= 0) {
      var col = cols[state.sort], vals = col.values, sign = state.desc ? -1 : 1;
      out.sort(function (a, b) {
        var x = vals[a], y = vals[b], mx = missing(x), my = missing(y);
        if (mx || my) return mx === my ? a - b : (mx ? 1 : -1);
        var d = col.kind === "text" ? (x < y ? -1 : x > y ? 1 : 0) : x - y;
        return sign * d || a - b;
      });
    }
    view = out;
    groups = state.group >= 0 ? grouped(state.group) : null;
  }
  function grouped(g) {
    var by = Object.create(null), order = [];
    view.forEach(function (i) {
      var key = cell(g, i);
      if (!(key in by)) { by[key] = []; order.push(key); }
      by[key].push(i);
    });
    return order.map(function (key) { return { key: key, rows: by[key] }; });
  }
  function aggregate(c, rows) {
    var col = cols[c];
    if (col.kind === "text") {
      var seen = Object.create(null), n = 0;
      rows.forEach(function (i) { if (!(col.values[i] in seen)) { seen[col.values[i]] = 1; n++; } });
      return n === 1 ? col.values[rows[0]] : n + " values";
    }
    var sum = 0, k = 0;
    rows.forEach(function (i) { var v = col.values[i]; if (v !== null) { sum += v; k++; } });
    return k ? "mean " + g3(sum / k) : "-";
  }

  function render() {
    var total = groups ? groups.length : view.length, pages = Math.max(1, Math.ceil(total / PAGE));
    state.page = Math.min(state.page, pages - 1);
    var from = state.page * PAGE, to = Math.min(total, from + PAGE), h = [];
    for (var k = from; k < to; k++) {
      if (groups) {
        var gr = groups[k];
        h.push('<tr class="group" data-k="' + k + '" data-n="' + gr.rows.length + '">');
        for (var c = 0; c < cols.length; c++) {
          var text = c === state.group
            ? "<b>" + esc(gr.key) + '</b> <span class="n">' + gr.rows.length + " runs</span>"
            : esc(aggregate(c, gr.rows));
          h.push('<td class="' + cols[c].kind + '">' + text + "</td>");
        }
      } else {
        var i = view[k];
        h.push('<tr class="run" data-i="' + i + '">');
        for (var c2 = 0; c2 < cols.length; c2++) h.push('<td class="' + cols[c2].kind + '">' + esc(cell(c2, i)) + "</td>");
      }
      h.push("</tr>");
    }
    $("rows").innerHTML = h.join("");
    $("count").textContent = view.length + " of " + N + " runs" + (groups ? " in " + groups.length + " groups" : "");
    $("page").textContent = total ? (from + 1) + "–" + to + " of " + total : "none";
    Array.prototype.forEach.call($("heads").cells, function (th, c) {
      th.setAttribute("aria-sort", c === state.sort ? (state.desc ? "descending" : "ascending") : "none");
    });
  }
  function update() { applyView(); render(); }

  function decode(sg) {
    var bin = atob(sg[4]), lo = sg[2], hi = sg[3], out = new Array(bin.length);
    for (var k = 0; k < bin.length; k++) out[k] = lo + (hi - lo) * bin.charCodeAt(k) / 255;
    return out;
  }
  function chart(sg, t) {
    var y = decode(sg), n = y.length, W = 660, H = 160, L = 64, R = 12, T = 10, B = 30;
    var lo = Math.min(0, Math.min.apply(null, y)), hi = Math.max(0, Math.max.apply(null, y));
    var peak = Math.max(Math.abs(lo), Math.abs(hi));
    if (hi === lo) hi = lo + 1;
    var X = function (k) { return L + (n > 1 ? k / (n - 1) : 0.5) * (W - L - R); };
    var Y = function (v) { return T + (hi - v) / (hi - lo) * (H - T - B); };
    var pts = y.map(function (v, k) { return X(k).toFixed(1) + "," + Y(v).toFixed(1); }).join(" ");
    return '<figure class="chart"><svg viewBox="0 0 ' + W + " " + H + '" width="' + W + '" height="' + H +
      '" data-signal="' + esc(sg[0]) + '" data-points="' + n + '" data-peak="' + peak + '">' +
      '<rect x="' + L + '" y="' + T + '" width="' + (W - L - R) + '" height="' + (H - T - B) + '" class="frame"/>' +
      '<line x1="' + L + '" x2="' + (W - R) + '" y1="' + Y(0) + '" y2="' + Y(0) + '" class="zero"/>' +
      '<polyline points="' + pts + '" class="trace"/>' +
      '<text x="' + (L - 4) + '" y="' + (T + 9) + '" text-anchor="end">' + g3(hi) + "</text>" +
      '<text x="' + (L - 4) + '" y="' + (H - B) + '" text-anchor="end">' + g3(lo) + "</text>" +
      '<text x="' + L + '" y="' + (H - 8) + '">' + g3(t[0]) + " s</text>" +
      '<text x="' + (W - R) + '" y="' + (H - 8) + '" text-anchor="end">' + g3(t[1]) + " s</text></svg>" +
      "<figcaption>" + esc(sg[0]) + " (" + esc(sg[1]) + "), peak |" + esc(sg[0]) + "| = " +
      '<span class="peak">' + g3(peak) + "</span></figcaption></figure>";
  }
  function detail(i) {
    if (series === null) series = JSON.parse($("explorer-series").textContent);
    var s = series[i], box = $("detail"), id = cols[D.run_id].values[i];
    var h = ["<h2>" + esc(cell(D.study, i)) + " · " + esc(cell(D.variant, i)) + " · " + esc(cell(D.point, i)) + "</h2>"];
    h.push('<table class="fields"><tbody>');
    cols.forEach(function (col, c) { h.push("<tr><th>" + esc(col.name) + "</th><td>" + esc(cell(c, i)) + "</td></tr>"); });
    h.push("</tbody></table>");
    if (!s) h.push('<p class="note">No time history of this run is stored (its folder has no timeseries.parquet).</p>');
    else s.signals.forEach(function (sg) { h.push(chart(sg, s.t)); });
    h.push('<button type="button" id="close">close</button>');
    box.innerHTML = h.join("");
    box.setAttribute("data-run", id);
    box.hidden = false;
    $("close").addEventListener("click", function () { box.hidden = true; });
  }

  function build() {
    var heads = $("heads"), filters = $("filters"), group = $("group");
    cols.forEach(function (col, c) {
      var th = document.createElement("th");
      th.textContent = col.name;
      th.title = "click to sort";
      th.addEventListener("click", function () {
        state.desc = state.sort === c ? !state.desc : false;
        state.sort = c;
        update();
      });
      heads.appendChild(th);
      var td = document.createElement("th"), input = document.createElement("input");
      input.setAttribute("data-c", c);
      input.placeholder = col.kind === "text" ? "text, =exact, a,b" : "<2, 1..3, =0.03";
      input.addEventListener("input", function () { state.filters[c] = input.value; state.page = 0; update(); });
      td.appendChild(input);
      filters.appendChild(td);
      var opt = document.createElement("option");
      opt.value = c;
      opt.textContent = col.name;
      group.appendChild(opt);
    });
    group.addEventListener("change", function () { state.group = +group.value; state.page = 0; update(); });
    $("prev").addEventListener("click", function () { state.page = Math.max(0, state.page - 1); render(); });
    $("next").addEventListener("click", function () { state.page += 1; render(); });
    $("clear").addEventListener("click", function () {
      state.filters = {};
      Array.prototype.forEach.call(filters.querySelectorAll("input"), function (x) { x.value = ""; });
      update();
    });
    $("rows").addEventListener("click", function (ev) {
      var tr = ev.target.closest("tr");
      if (!tr) return;
      if (tr.classList.contains("run")) detail(+tr.getAttribute("data-i"));
      else if (tr.classList.contains("group")) {
        var g = state.group, key = groups[+tr.getAttribute("data-k")].key;
        state.filters[g] = "=" + key;
        filters.querySelector('input[data-c="' + g + '"]').value = "=" + key;
        state.group = -1;
        group.value = "-1";
        state.page = 0;
        update();
      }
    });
  }

  build();
  update();
  $("load-ms").textContent = performance.now().toFixed(0);
  document.body.setAttribute("data-ready", "1");
})();
