<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Fallback name="Grasp">
      <SetGrippers name="Close grippers"/>
    </Fallback>
  </BehaviorTree>
</root>
