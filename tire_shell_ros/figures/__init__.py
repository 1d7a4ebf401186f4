"""
The report's Figures 5-15 (and a standing-wave figure) regenerated from the model.

``series`` computes every plotted number (pure, no matplotlib); ``render`` draws one figure;
``build.write_figures`` runs both and writes the PNGs and one long-format CSV.
"""
