"""Every default of the project in one place: the code, the CLI's help and docs/ read them from here.

Where the paper's value is far too slow on a 2-core CPU we choose a faster
default and say so beside it: the paper's value stays one flag away.
"""
from __future__ import annotations

# -- observations and datasets -------------------------------------------------------
IMAGE_PX = 256                  # side of a rendered observation (the paper's 256)
PAIRS = 2500                    # training tuples a dataset (the paper's 2500)
HOLDOUT = {"box_manipulation": 334, "box_stacking": 500, "shelf_arrangement": 2500}   # holdout tuples, as the paper's
COLLECT_WORKERS = 2             # rendering processes, each with its own Drake world
P_ACTION = 0.52                 # share of action pairs (the paper: ~1300 of 2500)
HOLDOUT_SEED_OFFSET = 1_000_003  # the holdout's episode seed is the dataset seed plus this
VAL_SEED_OFFSET = 2_000_029      # and the validation split's this

# -- training: name -> (our default, the paper's value, what it is) -------------------
TRAINING = {
    "latent_dim": (12, 12, "latent dimension, all models"),
    "image_size": (64, 256, "input side in px (images are resized with area averaging)"),
    "epochs_autoencoder": (30, 500, "epochs of AE, beta-VAE, PC-AE, PC-VAE"),
    "epochs_siamese": (100, 100, "epochs of PC-Siamese and CE-Siamese (at the budget 40 misread or refused 0.6-1.5 % "
                                 "of BM_st's fresh val images, 100 0.4-0.9 %, two seeds each: "
                                 "benchmarks/results/budget/bm_st_epochs.md)"),
    "batch_size": (64, 64, "tuples a batch (AE/VAE in the paper; ours for all)"),
    "lr": (1e-3, None, "Adam learning rate"),
    "base_channels": (8, None, "channels of the ResNet's first stage, doubling per stage (not stated in the paper)"),
    "stages_box": (4, None, "ResNet stages for the box tasks"),
    "stages_shelf": (6, None, "ResNet stages for the shelf (the paper's larger ResNet)"),
    "beta": (2.0, 2.0, "final beta of beta-VAE and PC-VAE (the appendix also says 1.5)"),
    "alpha": (100.0, 100.0, "final weight of the PC loss in PC-AE"),
    "gamma": (2500.0, 2500.0, "final weight of the PC loss in PC-VAE"),
    "warmup": (0.3, None, "share of epochs over which beta, alpha and gamma ramp up from 0"),
    "d_m_siamese": (0.5, 0.5, "PC-Siamese minimum action-pair distance (PC-AE/PC-VAE: measured from the plain model)"),
    "channels": (16, None, "Siamese conv channels"),
    "tau": (0.1, None, "NT-Xent temperature (not stated in the paper; one of SimCLR's values)"),
    "record_labels": (True, False, "CE-Siamese asks the robot's action records which images show the same state "
                                    "(learning/record_labels.py) instead of taking every other image as a negative"),
    "jitter": (True, False, "Siamese inputs get camera jitter (learning/augment.py): exposure, noise, blur, "
                             "shift, roll, zoom"),
    "latent_relu": (False, True, "ReLU on the Siamese latent (the paper's FC(x4, 12, relu)); it collapses NT-Xent"),
    "min_cluster_size": (5, 5, "HDBSCAN m of the roadmap (the paper: 5 in simulation, 2 on real data)"),
    "cluster_selection": ("records", "eom", "how the roadmap's nodes are found: records (one node per occupancy the "
                                            "robot's action records settle, HDBSCAN eom for the rest), eom or leaf "
                                            "(HDBSCAN alone)"),
    "min_edge_support": (1, 1, "action pairs a roadmap edge needs; 2 removed BM_st's shortcut edges as well as "
                               "deterministic_actions at 10000-20000 tuples but cut most edges at 2500"),
    "deterministic_actions": (True, False, "of a node's edges with the same recorded action keep only the best "
                                           "supported (BM_st, 20000 tuples: c_e 0.97 -> 1.00, % any 81 -> 99.5)"),
    "occupancy_head": (True, False, "train a per-cell occupancy reader beside the encoder from the action records "
                                    "(learning/occupancy.py): planning asks it which node an unclear image shows"),
    "radius_scale": (4.0, None, "refusal radius of a node / the 95th percentile of its members' distances to its "
                                "centre (2.5 refused 0.9-2.3 % of the val queries of BS_f and BM_st at 2500 tuples)"),
}


def training(name: str):
    """Our default of one training setting."""
    return TRAINING[name][0]


RADIUS_SCALE = training("radius_scale")
COLLAPSE_SHARE = 0.8            # a roadmap with fewer nodes than this share of the states the records tell apart collapsed

# -- evaluation and the comparison --------------------------------------------------
QUERIES = 1000                  # random start/goal holdout pairs of the planning metrics (the paper's 1000)
BENCHMARK_WORKERS = 2           # parallel training jobs without Ray

# -- planning and execution ---------------------------------------------------------
FRAMING_FIT_RATIO = 0.75        # where a non-square frame read cropped and squashed differ, the crop must fit this much better
                                # (12 wide renders, seeds 880000: crop/squashed fit ratio at most 0.53; 12 frames stretched
                                # from squares: 10.8 for the one whose crop read the wrong state, at least 0.41 for the rest)
OCCUPANCY_IMAGE_PX = 128        # the occupancy head's input side: finer than the encoder's (64 px read 1.6 % of fresh
                                # BM_st val images wrong, 128 px 0.08 %; val seed 41, 1201 images)
OCCUPANCY_WIDTH = 16            # its first convolution's channels (doubling to 64)
OCCUPANCY_EPOCHS = 40
MIN_CELL_CONFIDENCE = 0.5       # the head settles an image when every cell's p is <= 0.25 or >= 0.75 (chosen on val seed 41,
                                # 1201 images a task x 7 camera effects: 0 wrong readings; refused 0.30 / 0.45 / 0.11 %)
CELLS_RADIUS_REACH = 3.0        # a sure head's cells name the node of their state within 3x its radius, be it the nearest node or
                                # another (val: seed 4100, 1200 uniformly drawn renders a task x 7 camera effects,
                                # benchmarks/results/occupancy/reach_TASK.md; reach 2 / 2.5 / 3 all 0.024 / 0 / 0 % wrong, BM
                                # refused 0.17 / 0.14 / 0.10 %): beyond that, or without the head's word, the roadmap decides
MIN_READING_MARGIN = 0.3        # refuse an image nearer its second node than 1 / (1 - 0.3) x its nearest: it could show either
BLANK_STD = 4.0                 # grey levels: an image this flat shows no scene (refused)
APPEARANCE_IMAGES = 2500        # training images a run keeps as signatures, to recognise its task's scenes (all of them at the
                                # paper's budget: with 1024 of 2251, 2 of 150 fresh BM_st images were taken for box stacking)
APPEARANCE_MARGIN = 1.15        # a scene is known within 1.15x the farthest training image's nearest neighbour
COLOUR_MARGIN = 1.3             # colours are known within 1.3x the farthest training image's (val: seed 4100, 3000 uniformly
                                # drawn box-stacking renders, the farthest at 1.20x, refused at 1.15; every hostile recolouring
                                # refused as at 1.15 but inverted box-manipulation frames, 30.8 -> 29.2 %;
                                # benchmarks/results/colour_margin_val.md)
TASK_TIE = 1.5                  # tasks whose layouts lie within 1.5x of the nearest (each within its spread) are told apart by
                                # colour (val: seed 4100, 1200 uniformly drawn renders a task x 9 camera effects,
                                # benchmarks/results/task_recognition_val.md)
TASK_COLOUR_RATIO = 1.2         # ... the nearer colours must be 1.2x nearer, else the image is refused
MAX_PATHS = 100                 # shortest roadmap paths returned per query
MAX_PATHS_TRIED = 5             # of those, tried in the simulation one after another (fault-free open loop)
MAX_REPLANS = 5                 # closed loop: replans before it gives up
PERTURB_MAX = 1                 # at most this many injected perturbations an episode
SLIP_OPEN_AFTER_S = 1.0         # a slipping grasp: the fingers open this long after closing
CLOSED_LOOP_STEPS = 4           # closed loop step budget: this x (path length + replans + 1)
SUPPORT_HALF = 5                # confidence: an edge backed by n action pairs scores n / (n + 5)

# -- trajectories for the real arm (tamp/timing.py, scenes/robots.py) ----------------------
TIMING_SHARE = 0.9              # velocities, accelerations and jerks stay within this share of the robot's limits
CARRY_TCP_SPEED_M_S = 1.0       # while an object is carried (lift, transfer, lowering) the TCP moves at most this fast
CARRY_TCP_ACCEL_M_S2 = 4.0      # and accelerates at most this much. Unbounded, RRT transfers reached 1.9 m/s and
                                # 9-12 m/s2 and a held jar toppled (shelf 47 of 50 simulated). At 1.5 / 6.0 a bowl held by
                                # its rim turned in the pads over a fast transfer and toppled (shelf seed 4: 49 of 50);
                                # 1.0 / 4.0 simulated 50 of 50 on each of the shelf seeds 1, 2, 4 and 5
GRASP_FORCE_N = 40.0            # the fingers squeeze every object with this (a franka_gripper Grasp goal's force, within the
                                # hand's continuous 70 N; the simulation's too: 70 N simulated the same 100 % of the validation
                                # transitions with more placement error, shelf median 3.0 against 2.5 mm)
ON_PATH_TOL_RAD = 0.005         # a timed sample stays this close (each joint) to the collision-checked path
POSITION_MARGIN_RAD = 0.06      # planned configurations keep this far inside the robot's position limits
                                # (0.05 asked, plus the 0.005 a spline may stray from its checked segments)
ROS_SAMPLE_DT = 0.002           # s between the points of an exported ROS 2 JointTrajectory: the controller's quintic
                                # through positions, velocities and accelerations then stays within 0.91 of the limits
                                # (4 ms: 0.93, 5 ms: 0.98, 10 ms: 1.04 of joint 2's acceleration limit; one BM action)
