"""The parts of ``reports.verify``: what a check is, how numbers are compared, the evidence a
certificate is re-derived from (input files, a run folder, its frozen prior re-run), and the
signatures and prior commitments an auditor may hold. Only ``pac_certify`` is imported."""
