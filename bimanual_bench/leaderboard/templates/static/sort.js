/* Sorting of the leaderboard's tables (bimanual-bench leaderboard site): each sortable header holds a button
   (mouse or keyboard: Tab, then Enter or Space). A first press sorts ascending, the next reverses; the header's
   aria-sort says the order, #sort-status announces it. Cells sort by their data-value; a cell without one (no
   interval stored) goes last either way, and equal values keep the ranked order. */
(function () {
  "use strict";

  function value(cell) {
    var v = cell.getAttribute("data-value");
    return v === null || v === "" ? null : parseFloat(v);
  }

  function sortBy(table, headers, th, column) {
    var body = table.tBodies[0];
    var direction = th.getAttribute("aria-sort") === "ascending" ? "descending" : "ascending";
    var sign = direction === "ascending" ? 1 : -1;
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = value(a.cells[column]);
      var y = value(b.cells[column]);
      if (x === null || y === null) {
        if (x !== y) { return x === null ? 1 : -1; }
      } else if (x !== y) {
        return sign * (x - y);
      }
      return a.getAttribute("data-order") - b.getAttribute("data-order");
    });
    rows.forEach(function (row) { body.appendChild(row); });
    headers.forEach(function (other) {
      if (other.hasAttribute("aria-sort")) { other.setAttribute("aria-sort", "none"); }
    });
    th.setAttribute("aria-sort", direction);
    var status = document.getElementById("sort-status");
    if (status) { status.textContent = "Sorted by " + th.textContent.trim() + ", " + direction + "."; }
  }

  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    var headers = Array.prototype.slice.call(table.tHead.rows[0].cells);
    Array.prototype.forEach.call(table.tBodies[0].rows, function (row, i) { row.setAttribute("data-order", i); });
    headers.forEach(function (th, column) {
      var button = th.querySelector("button");
      if (button) {
        button.addEventListener("click", function () { sortBy(table, headers, th, column); });
      }
    });
  });
})();
