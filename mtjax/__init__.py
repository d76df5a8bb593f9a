"""mtjax: multi-teacher tabular Q-learning studies as one compiled JAX program."""
