"""The drivers: two ways to run the one core (DESIGN.md section 1).

``lockstep`` runs the world, the brains and the radio in one process;
``runtime`` runs each as an OS process over Zenoh; ``radio`` is the glue
both use to carry radio bundles through netem's link model.
"""
