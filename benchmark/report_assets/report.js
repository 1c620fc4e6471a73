(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("report-data").textContent);
  var NAME = {c: "correct", p: "position", r: "rotation", b: "both"};
  var OUTCOME = {fix: "fixed", brk: "broken", still: "still wrong", ok: "correct"};
  var page = 0, manual = "", active = {};
  function outcome(a, c) {
    if (a !== "c") return c === "c" ? "fix" : "still";
    return c === "c" ? "ok" : "brk";
  }
  D.steps.forEach(function (s) {
    s.flags = {fix: false, brk: false, still: false, differ: false};
    s.runs.forEach(function (r) {
      for (var i = 0; i < r.asm.length; i++) s.flags[outcome(r.asm[i], r.cor[i])] = true;
      if (r.cor !== s.runs[0].cor) s.flags.differ = true;
    });
  });
  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function pad(k) { return ("00" + k).slice(-3); }
  function src(run, s, kind) {
    kind = s.runs[run].same[kind] || kind;  // a picture equal to another is stored once
    return D.runs[run].dir + "/" + encodeURIComponent(s.m) + "/" + pad(s.k) + "-" + kind +
      "." + D.files[kind];
  }
  function picture(url, caption, boxes, classes) {
    var f = el("figure", {"class": "pic", style: "width:" + D.thumb + "px"});
    var wrap = el("div", {style: "position:relative;width:" + D.thumb + "px;height:" + D.thumb + "px"});
    wrap.appendChild(el("img", {src: url, loading: "lazy", width: D.thumb, height: D.thumb,
      alt: caption}));
    (boxes || []).forEach(function (b, i) {
      if (!b) return;
      var d = el("div", {"class": "box " + classes[i], style: "left:" + b[0] / 10 + "%;top:" +
        b[1] / 10 + "%;width:" + (b[2] - b[0]) / 10 + "%;height:" + (b[3] - b[1]) / 10 + "%"});
      d.appendChild(el("span", {}, String(i)));
      wrap.appendChild(d);
    });
    f.appendChild(wrap);
    f.appendChild(el("figcaption", {}, caption));
    return f;
  }
  function card(s) {
    var c = el("div", {"class": "step", id: "step-" + s.m + "-" + s.k});
    c.appendChild(el("h3", {}, "manual " + s.m + ", step " + s.k + " (" + s.parts.length +
      " parts)"));
    var pics = el("div", {"class": "pics"});
    if (s.from !== null) {
      pics.appendChild(picture(src(s.from, s, "manual"), "manual image", s.box,
        s.parts.map(function () { return "truth"; })));
      pics.appendChild(picture(src(s.from, s, "noisy"), "what the assembler saw (noisy)"));
    }
    s.runs.forEach(function (r, j) {
      var who = D.runs.length > 1 ? D.runs[j].label + ": " : "";
      if (!r.pic) {
        pics.appendChild(el("p", {"class": "nopic"}, who + D.runs[j].note));
        return;
      }
      var bad = 0, fixed = 0, broken = 0;
      var asmCls = [], corCls = [];
      for (var i = 0; i < r.asm.length; i++) {
        var o = outcome(r.asm[i], r.cor[i]);
        asmCls.push(r.asm[i] === "c" ? "ok" : "bad");
        corCls.push(o);
        if (r.asm[i] !== "c") bad++;
        if (o === "fix") fixed++;
        if (o === "brk") broken++;
      }
      pics.appendChild(picture(src(j, s, "asm"), who + "assembler: " + bad + " of " +
        r.asm.length + " wrong", r.asmBox, asmCls));
      pics.appendChild(picture(src(j, s, "cor"), who + "corrected: " + fixed + " fixed, " +
        broken + " broken", r.corBox, corCls));
    });
    c.appendChild(pics);
    var t = el("table", {"class": "parts"});
    var h = el("tr");
    ["#", "part", "colour"].forEach(function (x) { h.appendChild(el("th", {}, x)); });
    s.runs.forEach(function (r, j) {
      var p = D.runs.length > 1 ? D.runs[j].label + ": " : "";
      [p + "assembler", p + "corrector says", p + "corrected", p + "outcome", p + "valid"]
        .forEach(function (x) { h.appendChild(el("th", {}, x)); });
    });
    t.appendChild(h);
    s.parts.forEach(function (part, i) {
      var tr = el("tr");
      tr.appendChild(el("td", {}, String(part[0])));
      tr.appendChild(el("td", {}, part[1]));
      var sw = el("td");
      sw.appendChild(el("span", {"class": "swatch", style: "background:" + part[2]}));
      tr.appendChild(sw);
      s.runs.forEach(function (r) {
        var o = outcome(r.asm[i], r.cor[i]);
        tr.appendChild(el("td", {"class": r.asm[i] === "c" ? "s-c" : "s-w"}, NAME[r.asm[i]]));
        tr.appendChild(el("td", {}, NAME[r.pred[i]]));
        tr.appendChild(el("td", {"class": r.cor[i] === "c" ? "s-c" : "s-w"}, NAME[r.cor[i]]));
        tr.appendChild(el("td", {"class": o === "ok" || o === "fix" ? "s-c" : "s-w"}, OUTCOME[o]));
        tr.appendChild(el("td", {}, r.valid[i] === "1" ? "yes" : "no"));
      });
      t.appendChild(tr);
    });
    c.appendChild(t);
    return c;
  }
  function shown() {
    return D.steps.filter(function (s) {
      if (manual && s.m !== manual) return false;
      for (var f in active) if (active[f] && !s.flags[f]) return false;
      return true;
    });
  }
  function draw() {
    var list = shown(), n = list.length, per = D.perPage;
    var pages = Math.max(1, Math.ceil(n / per));
    page = Math.min(page, pages - 1);
    var box = document.getElementById("step-list");
    box.textContent = "";
    list.slice(page * per, page * per + per).forEach(function (s) { box.appendChild(card(s)); });
    document.getElementById("count").textContent = n ? "steps " + (page * per + 1) + "-" +
      Math.min(n, page * per + per) + " of " + n : "no step matches";
    document.getElementById("prev").disabled = page === 0;
    document.getElementById("next").disabled = page >= pages - 1;
  }
  var select = document.getElementById("manual-select");
  var seen = {};
  D.steps.forEach(function (s) {
    if (!seen[s.m]) { seen[s.m] = 1; select.appendChild(el("option", {value: s.m}, s.m)); }
  });
  select.addEventListener("change", function () { manual = select.value; page = 0; draw(); });
  document.querySelectorAll("input[data-filter]").forEach(function (c) {
    c.addEventListener("change", function () {
      active[c.getAttribute("data-filter")] = c.checked; page = 0; draw();
    });
  });
  document.getElementById("prev").addEventListener("click", function () { page--; draw(); });
  document.getElementById("next").addEventListener("click", function () { page++; draw(); });
  document.querySelectorAll("#manuals tbody tr").forEach(function (tr) {
    tr.addEventListener("click", function () {
      manual = select.value = tr.getAttribute("data-manual"); page = 0; draw();
      document.getElementById("steps").scrollIntoView();
    });
  });
  document.querySelectorAll("table.sortable").forEach(function (table) {
    table.querySelectorAll("thead th").forEach(function (th, col) {
      th.addEventListener("click", function () {
        var asc = !th.classList.contains("asc");
        table.querySelectorAll("thead th").forEach(function (o) {
          o.classList.remove("asc", "desc");
        });
        th.classList.add(asc ? "asc" : "desc");
        var text = th.getAttribute("data-type") === "text";
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = a.cells[col].getAttribute("data-value"), y = b.cells[col].getAttribute("data-value");
          var r = text ? x.localeCompare(y, undefined, {numeric: true}) :
            (x === "" ? -Infinity : +x) - (y === "" ? -Infinity : +y);
          return asc ? r : -r;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
  draw();
})();
