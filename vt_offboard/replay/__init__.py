"""Log replay analysis: readers (ours, .tlog, .ulg, .bin) → one columnar form → the law → metrics,
plots and a report."""
