# VISO-Grasp (the paper's strategy, §IV): observe every tick (AMOV3D, grasp generation, RT-UMGF fusion);
# if the target is not found, the VLM names the object that most likely hides it and that becomes the
# focus; a focus Below something -> grasp that first; High occluders -> follow the V-NBV field until
# the execution criteria hold (q* > q_max and kappa* > kappa_max) or it stagnates; at stagnation
# without q* > q_max, ask the VLM for the removal order and grasp that object. After every grasp,
# return to the initial view and re-plan; stop when the target is held.
tree: viso_grasp

parameters:
  q_max: 0.5              # execution criterion i: quality of the best fused grasp
  kappa_max: 60.0         # execution criterion ii: vMF precision of its baseline
  radius_m: 0.30          # V-NBV hemisphere radius R_s around the focus (public code: 0.3 m)
  seek_budget_s: 30.0     # sim time to find a grasp in one cycle before starting over
  fuse: true              # RT-UMGF fusion across frames (false: latest frame only)
  cycles: 12              # failed cycles (no grasp found in budget) tolerated before giving up

subtrees:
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
    # The planner works on the target when known; otherwise on the occluder the VLM names (asked once
    # per cycle: the answer stays until the cycle ends).
    Selector:
      name: ChooseFocus
      memory: false
      children:
        - DecideGraspOrder: {name: DecideOnKnownFocus, q_max: "${q_max}"}
        - Sequence:
            name: ReasonAboutOcclusion
            memory: true
            children:
              - FindOccluder: {name: AskWhatHidesTarget}
              - DecideGraspOrder: {name: DecideOnOccluder, q_max: "${q_max}"}

  ReadyOrMove:
    Selector:
      name: ReadyOrMove
      memory: false
      children:
        - GraspCriteriaMet: {name: GraspReady, q_max: "${q_max}", kappa_max: "${kappa_max}"}
        - Inverter:                  # at the next-best view, fall through to the removal order
            name: UntilStagnation
            child:
              MoveAlongField: {name: FollowVNBV, radius_m: "${radius_m}"}
        - Sequence:
            name: SwitchTargetAtStagnation
            memory: true
            children:
              - AskRemovalOrder: {name: AskRemovalOrder}
              - WaitSimTime: {name: GraspNewTargetWhenReady, duration_s: "${seek_budget_s}"}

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
