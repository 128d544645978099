# Building blocks shared by the shipped strategies (no root: included by the strategy files).
# FetchTarget: the grasp cycle of the paper (§IV) — return to the start view, seek a grasp (observe,
# choose the focus, grasp when the criteria hold or else move along V-NBV, switch target at
# stagnation), grasp, repeat until the target is held. Observe: one perception + grasp-fusion update per tick. ChooseFocus: the grasp-order rules on the
# target, or on the occluder the VLM names while the target is unknown. SwitchTargetAtStagnation:
# ask the VLM for the removal order when the view is final and no grasp is good enough; if the new
# target has no grasp meeting the criteria within switch_wait_s, look from the fallback view (top-down)
# and wait there for the rest of the seek budget.
# GraspAndRelease: execute the selected grasp, then release and update beliefs either way.
tree: common

parameters:
  q_max: 0.5              # execution criterion i: quality of the best fused grasp
  kappa_max: 30.0         # execution criterion ii: vMF precision of its baseline
  fuse: true              # RT-UMGF fusion across views (false: latest frame only)
  seek_budget_s: 30.0     # sim time to find a grasp in one cycle before starting over
  start_view: initial     # view each cycle starts from: initial (45 deg) or top_down
  view_planning: true     # High occluders trigger V-NBV (false: the start view is final)
  radius_m: 0.30          # V-NBV hemisphere radius R_s around the focus (public code: 0.3 m)
  cycles: 12              # failed cycles (no grasp found in budget) tolerated before giving up
  switch_wait_s: 3.0      # after a target switch at stagnation: time for its grasps at this view...
  fallback_view: top_down # ... before looking from this view (initial or top_down)

subtrees:
  FetchTarget:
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
                      - MoveToView: {name: ReturnToStartView, view: "${start_view}"}
                      - Timeout:
                          name: SeekBudget
                          duration_s: "${seek_budget_s}"
                          child:
                            Sequence:
                              name: SeekGrasp
                              memory: false
                              children:
                                - subtree: Observe
                                - subtree: ChooseFocus
                                - subtree: ReadyOrMove
                      - subtree: GraspAndRelease

  ReadyOrMove:
    Selector:
      name: ReadyOrMove
      memory: false
      children:
        - GraspCriteriaMet: {name: GraspReady, q_max: "${q_max}", kappa_max: "${kappa_max}"}
        - Inverter:               # at the next-best view, fall through to the removal order
            name: UntilStagnation
            child:
              MoveAlongField: {name: FollowVNBV, radius_m: "${radius_m}"}
        - subtree: SwitchTargetAtStagnation

  Observe:
    Sequence:
      name: Observe
      memory: false
      children:
        - CaptureFrame: {name: Capture}
        - UpdateObjectList: {name: AMOV3D}
        - GenerateGrasps: {name: GenerateGrasps}
        - FuseGrasps: {name: FuseGrasps, fuse: "${fuse}"}

  ChooseFocus:
    Selector:
      name: ChooseFocus
      memory: false
      children:
        - DecideGraspOrder: {name: DecideOnKnownFocus, q_max: "${q_max}", view_planning: "${view_planning}"}
        - Sequence:
            name: ReasonAboutOcclusion
            memory: true
            children:
              - FindOccluder: {name: AskWhatHidesTarget}
              - DecideGraspOrder: {name: DecideOnOccluder, q_max: "${q_max}", view_planning: "${view_planning}"}

  SwitchTargetAtStagnation:
    Sequence:
      name: SwitchTargetAtStagnation
      memory: true
      children:
        - AskRemovalOrder: {name: AskRemovalOrder}
        - WaitSimTime: {name: GraspNewTargetHere, duration_s: "${switch_wait_s}"}
        - MoveToView: {name: LookFromFallbackView, view: "${fallback_view}"}
        - WaitSimTime: {name: GraspNewTargetWhenReady, duration_s: .inf}   # until the seek budget ends

  GraspAndRelease:
    Sequence:
      name: GraspSelected
      memory: true
      children:
        - SelectGrasp: {name: SelectGrasp}
        - Selector:
            name: GraspAndRelease
            memory: true
            children:
              - Sequence:
                  name: GraspHeld
                  memory: true
                  children:
                    - ExecuteGrasp: {name: ExecuteGrasp}
                    - ReleaseObject: {name: PlaceAside}
              - ReleaseObject: {name: ClearFailedAttempt}

blackboard:
  target_held: false
  at_stagnation: false
  occluder_id: null
  removal_id: null
  vlm_log: []
  camera_path: null
  grasp_quality: {}
