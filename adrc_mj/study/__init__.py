"""The paper's simulation study: the linear plant propagated exactly, its scenarios, the costs in closed form."""
