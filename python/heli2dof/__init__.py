"""Closed-loop studies of the Heli2Dof FMUs with fmpy: scenarios, metrics, figures, report."""
