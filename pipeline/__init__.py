"""The product's jobs, above `learning` and `tamp`: reading a user's images, choosing the run, `plan`
(images -> actions -> simulated, verified execution) and its typed report, the closed-loop policy,
storyboards and the demo."""
