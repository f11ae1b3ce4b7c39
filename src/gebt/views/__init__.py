"""What people look at: `plots` (every matplotlib figure), `replay` (the offline HTML replay of flights) and
`report` (the HTML page about an evolve run). They read results; nothing here flies or evolves anything but
the held-out comparison a report asks gebt.comparison for.
"""
