<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence name="Drive">
      <StopBase name="Stop"/>
      <NavigateToPose name="Drive" goal="{/task/nav_goal}"/>
    </Sequence>
  </BehaviorTree>
</root>
