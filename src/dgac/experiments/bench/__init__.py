"""The benchmark grid (``dgac bench``): planning its runs, running one, dispatching them on Ray, their result files."""
