# Breyer et al.'s closed-loop next-best-view baseline (IROS 2022), the paper's comparison (§V).
# PRIVILEGED INPUT: like the paper's comparison (hand-annotated there), it is given the axis-aligned
# boxes of the target and the objects near it; in simulation from the referee's ground truth
# (service privileged_target_boxes, read only by TargetFromPrivilegedBox). No VLM, no detector.
# Every tick: integrate the frame into a TSDF around the target box, generate grasps on the frame with
# their contacts in the target box (no fusion across frames). A few times per second: information
# gain of the reachable half-sphere views (two rings x eight azimuths) by ray casting into the target
# box; move toward the best view. Stop when the best grasp is stable with high quality, the gain is
# exhausted, or after max_views views; then grasp. Same grasp cycle as viso_grasp.yaml: after every
# grasp, return to the initial view and start again with a fresh TSDF; stop when the target is held.
# The grasp itself is grasp_and_release.yaml's GraspAndRelease (the same execution and release as viso_grasp).
tree: breyer_nbv

parameters:
  replan_period_s: 0.25   # information gain re-planned at 4 Hz (original policy rate)
  max_views: 80           # stop after this many views (original max_views)
  min_gain: 10            # gain exhausted below this many voxels (original min_gain)
  stable_updates: 10      # best grasp stable for this many updates (original T)
  min_quality: 0.5        # ... each with quality above this
  seek_budget_s: 30.0     # sim time to find a grasp in one cycle before starting over
  cycles: 12              # failed cycles tolerated before giving up

subtrees:
  Observe:
    Sequence:
      name: Observe
      memory: false
      children:
        - CaptureFrame: {name: Capture}
        - TargetFromPrivilegedBox: {name: PrivilegedTargetBox}
        - IntegrateTsdf: {name: IntegrateTsdf}
        - GenerateGraspsInBox: {name: GenerateTargetGrasps}
        - FuseGrasps: {name: LatestGrasps, fuse: false}

  StopOrMove:
    Selector:
      name: StopOrMove
      memory: false
      children:
        - NbvSearchDone:
            name: StopRule
            max_views: "${max_views}"
            stable_updates: "${stable_updates}"
            min_quality: "${min_quality}"
        - Repeat:
            name: KeepMoving
            num_success: -1
            child:
              Sequence:
                name: PlanAndMove
                memory: false
                children:
                  - RateLimit:
                      name: Replan
                      period_s: "${replan_period_s}"
                      child:
                        SelectNextBestView: {name: SelectNbv, min_gain: "${min_gain}"}
                  - MoveToViewPose: {name: MoveToNbv}

root:
  Selector:
    name: FetchTarget
    memory: false
    children:
      - CheckBlackboardFlag: {name: TargetHeld, key: target_held}
      - Retry:
          name: StartOverAfterFailedCycle
          num_failures: "${cycles}"
          child:
            Repeat:
              name: GraspUntilTargetHeld
              num_success: -1
              child:
                Sequence:
                  name: GraspCycle
                  memory: true
                  children:
                    - MoveToView: {name: ReturnToInitialView, view: initial}
                    - SetBlackboard: {name: FreshTsdf, key: tsdf, value: null}
                    - SetBlackboard: {name: FreshGain, key: ig_exhausted, value: false}
                    - Timeout:
                        name: SeekBudget
                        duration_s: "${seek_budget_s}"
                        child:
                          Sequence:
                            name: SeekGrasp
                            memory: false
                            children:
                              - subtree: Observe
                              - subtree: StopOrMove
                    - SelectGrasp: {name: SelectGrasp}
                    - include: {file: grasp_and_release.yaml, subtree: GraspAndRelease}

blackboard:
  target_held: false
  tsdf: null
  ig_exhausted: false
