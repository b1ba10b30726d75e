"""What people look at: the figures, the paper reproduction page and the sweep study page."""
